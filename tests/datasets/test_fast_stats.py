"""fast_stats.numeric_episode_stats against lerobot's compute_episode_stats, to the bit (values, dtypes, shapes)."""

import numpy as np
import pytest
from lerobot.datasets.compute_stats import compute_episode_stats

from lerobot_fork.datasets.fast_stats import numeric_episode_stats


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
