"""fast_stats.numeric_episode_stats against lerobot's compute_episode_stats, to the bit (values, dtypes, shapes)."""

import numpy as np
import pytest
from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats

from lerobot_fork.datasets.fast_stats import StatsFold, numeric_episode_stats


def lerobot_stats(columns: dict) -> dict:
    return {
        key: compute_episode_stats({key: value}, {key: {"dtype": str(value.dtype)}})[key]
        for key, value in columns.items()
    }


def assert_same(found: dict, expected: dict) -> None:
    assert list(found) == list(expected)
    for key, stats in expected.items():
        assert list(found[key]) == list(stats), key
        for name, value in stats.items():
            np.testing.assert_array_equal(found[key][name], value, strict=True, err_msg=f"{key} {name}")
            # assert_array_equal takes -0.0 == 0.0; stats.json does not
            assert found[key][name].tobytes() == value.tobytes(), f"{key} {name}"


def random_column(rng: np.random.Generator, kind: str, shape: tuple) -> np.ndarray:
    scale = 10.0 ** rng.integers(-12, 9)  # tiny ranges: the 1e-10 edge padding matters or rounds away
    values = rng.normal(size=shape) * scale + rng.choice([0.0, 1.0, -3.5]) * scale * 10
    if kind == "float32":
        return values.astype(np.float32)
    if kind == "float64":
        return values
    if kind == "coarse32":  # many ties: several frames in one bin, empty bins between
        return np.round(values / scale * 2).astype(np.float32)
    if kind == "int64":
        return np.round(values / scale * 50).astype(np.int64)
    if kind == "int16":
        return np.round(values / scale * 50).astype(np.int16)
    if kind == "uint8":
        return rng.integers(0, 256, size=shape, dtype=np.uint8)
    if kind == "bool":
        return values > 0
    if kind == "constant32":
        return np.full(shape, np.float32(values.flat[0]))
    if kind == "constant64":
        return np.full(shape, values.flat[0])
    if kind == "zeros":
        return np.zeros(shape, dtype=np.float32)
    if kind == "negzero":
        return np.full(shape, -0.0, dtype=np.float32)
    raise AssertionError(kind)


KINDS = [
    "float32",
    "float64",
    "coarse32",
    "int64",
    "int16",
    "uint8",
    "bool",
    "constant32",
    "constant64",
    "zeros",
    "negzero",
]


@pytest.mark.parametrize("length", [1, 2, 3, 7, 100, 1001, 20_000])
def test_equals_lerobot_on_every_kind_of_column(length):
    rng = np.random.default_rng(length)
    columns = {}
    for kind in KINDS:
        columns[f"{kind}/1d"] = random_column(rng, kind, (length,))
        columns[f"{kind}/2d"] = random_column(rng, kind, (length, int(rng.integers(1, 8))))
    columns["float32/3d"] = random_column(rng, "float32", (length, 3, 2))
    columns["int64/3d"] = random_column(rng, "int64", (length, 2, 4))
    assert_same(numeric_episode_stats(columns), lerobot_stats(columns))


def test_equals_lerobot_on_random_mixes():
    rng = np.random.default_rng(0)
    for _ in range(150):
        length = int(rng.choice([2, 4, 5, 17, 64, 120, 333]))
        columns = {}
        for j in range(int(rng.integers(1, 6))):
            kind = str(rng.choice(KINDS))
            shape = (length,) if rng.random() < 0.3 else (length, int(rng.integers(1, 10)))
            columns[f"k{j}"] = random_column(rng, kind, shape)
        assert_same(numeric_episode_stats(columns), lerobot_stats(columns))


def test_columns_of_different_lengths_in_one_call():
    rng = np.random.default_rng(1)
    columns = {
        "a": random_column(rng, "float32", (50, 3)),
        "b": random_column(rng, "float32", (80, 3)),
        "c": random_column(rng, "float32", (50, 2, 3)),  # 100 rows of 3 after lerobot's reshape
        "d": random_column(rng, "float32", (100, 3)),
    }
    assert_same(numeric_episode_stats(columns), lerobot_stats(columns))


def test_non_contiguous_and_non_finite_columns_equal_lerobot():
    rng = np.random.default_rng(2)
    wide = rng.normal(size=(90, 8)).astype(np.float32)
    with_nan = rng.normal(size=(40, 3))
    with_nan[5, 1] = np.nan
    columns = {"strided": wide[::2, 1::3], "fortran": np.asfortranarray(wide), "nan": with_nan}
    with np.errstate(invalid="ignore"):
        assert_same(numeric_episode_stats(columns), lerobot_stats(columns))


def _episode_stats(rng, length, extra=False):
    columns = {"observation.state": rng.normal(size=(length, 5)).astype(np.float32),
               "action": rng.normal(size=(length, 3)),  # float64
               "timestamp": (np.arange(length) / 20).astype(np.float32),
               "index": np.arange(length) + int(rng.integers(1000)),
               "next.success": rng.random(length) < 0.1,
               "observation.image": rng.random((length, 3, 1, 1)).astype(np.float32)}
    if extra:
        columns["observation.extra"] = rng.normal(size=(length, 2)).astype(np.float32)
    stats = numeric_episode_stats({k: v for k, v in columns.items() if k != "observation.image"})
    stats["observation.image"] = {s: v.reshape(3, 1, 1) if s != "count" else v
                                  for s, v in numeric_episode_stats({"i": columns["observation.image"][:, :, 0, 0]})["i"].items()}
    return stats


def _assert_same(a, b):
    assert set(a) == set(b)
    for key in a:
        assert set(a[key]) == set(b[key]), key
        for name in a[key]:
            x, y = a[key][name], b[key][name]
            assert x.dtype == y.dtype and x.shape == y.shape, (key, name, x.dtype, y.dtype, x.shape, y.shape)
            assert x.tobytes() == y.tobytes(), (key, name)


@pytest.mark.parametrize("episodes", [1, 2, 3, 40])
def test_stats_fold_is_lerobots_fold_to_the_bit(episodes):
    rng = np.random.default_rng(episodes)
    stream = [_episode_stats(rng, int(rng.integers(2, 200))) for _ in range(episodes)]
    fold, expected = StatsFold(), None
    assert fold.result() is None
    for stats in stream:
        fold.add(stats)
        expected = stats if expected is None else aggregate_stats([expected, stats])
        _assert_same(fold.result(), expected)  # at every step, also while the flat form holds it


def test_stats_fold_takes_lerobots_path_for_an_episode_that_looks_otherwise():
    rng = np.random.default_rng(7)
    stream = [_episode_stats(rng, 50) for _ in range(5)] + [_episode_stats(rng, 60, extra=True)] + \
        [_episode_stats(rng, 70) for _ in range(4)]
    stream[8]["action"] = {s: v.astype(np.float32) if s != "count" else v for s, v in stream[8]["action"].items()}
    fold, expected = StatsFold(), None
    for stats in stream:
        fold.add(stats)
        expected = stats if expected is None else aggregate_stats([expected, stats])
    _assert_same(fold.result(), expected)


def test_stats_fold_keeps_its_flat_form_when_quantile_dtypes_vary(monkeypatch):
    """lerobot's per-episode quantiles come as float32 or float64 depending on the values; the accumulated ones
    are float64, so either folds alike: the flat form holds (lerobot's function runs only for the first folds)
    and the result equals lerobot's fold to the bit at every step."""
    import lerobot.datasets.compute_stats as compute_stats

    rng = np.random.default_rng(3)
    stream = [_episode_stats(rng, int(rng.integers(2, 200))) for _ in range(30)]
    for k, stats in enumerate(stream):
        for key in stats:
            for name in stats[key]:
                if name.startswith("q"):
                    stats[key][name] = stats[key][name].astype(np.float32 if (k + len(key)) % 2 else np.float64)
    expected = [stream[0]]
    for stats in stream[1:]:
        expected.append(aggregate_stats([expected[-1], stats]))
    calls = []
    monkeypatch.setattr(compute_stats, "aggregate_stats", lambda s: (calls.append(1), aggregate_stats(s))[1])
    fold = StatsFold()
    for stats, want in zip(stream, expected):
        fold.add(stats)
        _assert_same(fold.result(), want)
    assert len(calls) <= 2, f"lerobot's fold ran {len(calls)} times: the flat form was rebuilt"
