import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from lerobot.utils.constants import ACTION, DONE, OBS_STATE

from lerobot_fork.datasets.fast_stats import numeric_episode_stats
from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset
from lerobot_fork.datasets.parallel_writer import Finisher, PackedStats, prepare, write_part

FEATURES = {OBS_STATE: {"dtype": "float32", "shape": (5,), "names": None},
            ACTION: {"dtype": "float32", "shape": (3,), "names": None},
            DONE: {"dtype": "bool", "shape": (1,), "names": None}}


def make_episodes(count: int) -> list[dict]:
    rng = np.random.default_rng(0)
    return [{OBS_STATE: rng.normal(size=(12 + 3 * e, 5)), ACTION: rng.uniform(-1, 1, (12 + 3 * e, 3)),
             DONE: np.arange(12 + 3 * e) == 11 + 3 * e, "task": "pick" if e % 2 else "place"} for e in range(count)]


def identical(a: list[dict], b: list[dict]) -> bool:
    """Same keys in the same order, and arrays of the same dtype, shape and bytes."""
    return len(a) == len(b) and all(
        list(x) == list(y) and all(
            list(x[k]) == list(y[k]) and all(
                type(x[k][s]) is type(y[k][s]) and x[k][s].dtype == y[k][s].dtype and x[k][s].shape == y[k][s].shape
                and x[k][s].tobytes() == y[k][s].tobytes() for s in x[k]) for k in x)
        for x, y in zip(a, b))


def test_packed_stats_unpack_to_the_same_arrays_across_layouts():
    rng = np.random.default_rng(0)
    stats = []
    for e in range(9):
        frames = 3 + e
        episode = numeric_episode_stats({
            "state": rng.normal(size=(frames, 4)).astype(np.float32 if e % 2 else np.float64),
            "flag": np.arange(frames) % 2 == 0, "index": np.arange(frames),
            "constant": np.zeros(frames, np.float32)})  # its quantiles are bin edges: float32, not float64
        if e == 4:  # 0-d and multi-dimensional statistics, and another key order
            episode = {"image": {"mean": rng.random((3, 1, 1)), "count": np.array(5)}, **episode}
        stats.append(episode)
    packed = PackedStats.pack(stats)
    assert len(packed.layouts) >= 3 and packed.loose is None
    out = packed.unpack()
    assert identical(out, stats)
    value = out[4]["image"]["count"]
    assert isinstance(value, np.ndarray) and value.shape == ()
    for episode in out:
        for feature in episode.values():
            for array in feature.values():
                assert array.flags.writeable and array.flags.c_contiguous
    assert PackedStats.pack([]).unpack() == []


def test_packed_stats_keep_anything_else_as_it_is():
    stats = [{"x": {"mean": np.zeros(2), "note": "text"}}, {"x": {"mean": np.zeros(2, dtype=object)}},
             {"x": {"mean": np.zeros(2)}, "y": {}}, {}]
    for s in stats:
        packed = PackedStats.pack([s])
        assert packed.loose == [s] and packed.unpack()[0] is s


@pytest.mark.parametrize("part_size", [1, 4, 13])
def test_parts_and_finisher_equal_the_sequential_writer(tmp_path, part_size):
    """Frames, meta/episodes rows (their columns, order and types; but for the placement columns), info and
    stats as write_lerobot_dataset's; a data file and a meta/episodes file per part; lerobot loads it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    episodes = make_episodes(13)
    reference = write_lerobot_dataset(tmp_path / "reference", "local/x", 20, FEATURES, episodes, progress=False)
    staging = tmp_path / "parts"
    meta, layout = prepare(staging, "local/x", 20, FEATURES, [e["task"] for e in episodes])
    finisher, first_index = Finisher(staging, meta), 0
    for k, start in enumerate(range(0, len(episodes), part_size)):
        part = episodes[start:start + part_size]
        finisher.add(write_part(staging, layout, k, part, start, first_index))
        first_index += sum(len(e[ACTION]) for e in part)
    finisher.close()

    def read(root, pattern):
        return pq.ParquetDataset(sorted(root.glob(pattern))).read()

    parts = -(-len(episodes) // part_size)
    assert read(staging, "data/*/*.parquet").to_pylist() == read(reference, "data/*/*.parquet").to_pylist()
    found, expected = read(staging, "meta/episodes/*/*.parquet"), read(reference, "meta/episodes/*/*.parquet")
    assert found.schema == expected.schema
    placement = [k for k in found.column_names if k.startswith(("data/", "meta/episodes/"))]
    assert found.drop(placement).to_pylist() == expected.drop(placement).to_pylist()
    for prefix in ("data", "meta/episodes"):
        assert len(list(staging.glob(f"{prefix}/*/*.parquet"))) == parts
        assert len({(r[f"{prefix}/chunk_index"], r[f"{prefix}/file_index"]) for r in found.to_pylist()}) == parts
    assert not list(staging.rglob(".*partial*"))
    assert (staging / "meta/stats.json").read_text() == (reference / "meta/stats.json").read_text()
    info, expected_info = (json.loads((root / "meta/info.json").read_text()) for root in (staging, reference))
    assert info == expected_info
    loaded = LeRobotDataset("local/x", root=staging)
    assert loaded.meta.total_episodes == len(episodes) and len(loaded) == first_index
    np.testing.assert_array_equal(loaded[first_index - 1][ACTION].numpy(), episodes[-1][ACTION][-1].astype(np.float32))


def test_a_part_whose_worker_was_killed_mid_write_is_rewritten_and_its_leftovers_removed(tmp_path, monkeypatch):
    """A worker killed mid-part (SIGKILL: no `finally` runs) leaves its temporary file; the retry writes the part
    under its own name, and Finisher.close removes the leftover, so the output equals the sequential writer's."""
    import multiprocessing
    import os
    import signal

    from lerobot_fork.datasets import parallel_writer

    episodes = make_episodes(4)
    reference = write_lerobot_dataset(tmp_path / "reference", "local/x", 20, FEATURES, episodes, progress=False)
    staging = tmp_path / "parts"
    meta, layout = prepare(staging, "local/x", 20, FEATURES, [e["task"] for e in episodes])
    real = parallel_writer.episode_table

    def killed_on_the_second_episode(episode, *args):
        if episode is episodes[1]:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(episode, *args)

    monkeypatch.setattr(parallel_writer, "episode_table", killed_on_the_second_episode)
    child = multiprocessing.get_context("fork").Process(target=write_part, args=(staging, layout, 0, episodes, 0, 0))
    child.start()
    child.join()
    assert child.exitcode == -signal.SIGKILL
    left = list(staging.rglob(".*partial*"))
    assert [p.name for p in left] == [f".file-000.parquet.partial-{child.pid}"]
    monkeypatch.setattr(parallel_writer, "episode_table", real)
    finisher = Finisher(staging, meta)
    finisher.add(write_part(staging, layout, 0, episodes, 0, 0))  # the retry, in another process
    assert list(staging.rglob(".*partial*")) == left  # not its own: the killed worker's
    finisher.close()
    assert not list(staging.rglob(".*partial*"))
    found = pq.ParquetDataset(sorted(staging.glob("data/*/*.parquet"))).read()
    assert found.to_pylist() == pq.ParquetDataset(sorted(reference.glob("data/*/*.parquet"))).read().to_pylist()
