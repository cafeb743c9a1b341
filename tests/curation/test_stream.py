"""The streaming curate: batch size and the calibration cap change nothing they should not, and a state-space
curation never loads the whole dataset."""

import numpy as np
import pandas as pd
import pytest

from lerobot_fork.core import get_preset
from lerobot_fork.core.detectors import mine
from lerobot_fork.core.synthetic import planted_task
from lerobot_fork.curation import stream
from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.curation.labels import Labels
from lerobot_fork.curation.roles import discrete_columns_of, infer_discrete_columns
from lerobot_fork.datasets.source import SourceDataset
from lerobot_fork.datasets.synthetic_pairs import write_synthetic_pairs


class _Roles:
    continuous_action_columns, discrete_action_columns = None, ()


class _Inputs:
    roles = _Roles()

    def __init__(self, episodes):
        self.episodes = episodes

    def __call__(self, ep):
        return self.episodes[ep]


@pytest.mark.parametrize("preset", ["paper", "auto", "action_onset", "onset"])
def test_batches_give_the_forks_of_one_call(preset):
    pairs = [p[:4] for p in planted_task(np.random.default_rng(3), pairs=7, dim=6, adim=3)]
    episodes = {}
    usable = []
    for k, (os_, as_, of, af) in enumerate(pairs):
        episodes[2 * k], episodes[2 * k + 1] = (os_, as_), (of, af)
        usable.append((k, 2 * k, 2 * k + 1, None))
    miner = get_preset(preset)
    successes = [episodes[2 * k] for k in range(len(pairs))]
    whole = mine(pairs, miner, list(range(len(pairs))), successes=successes)
    forks, report, _ = stream.mine_in_batches(usable, _Inputs(episodes), miner, successes, batch=3,
                                              report_pairs=4, progress=False)
    assert [(f.tau_s, f.tau_f, f.keep_len, f.fallback) for f in forks.values()] == \
        [(whole[k].tau_s, whole[k].tau_f, whole[k].keep_len, whole[k].fallback) for k in range(len(pairs))]
    assert [f.score_max for f in forks.values()] == [whole[k].score_max for k in range(len(pairs))]
    assert sorted(report) == [0, 1, 2, 3]
    np.testing.assert_array_equal(report[3].score, whole[3].score)


def test_calibration_set_is_capped_and_spread():
    labels = Labels(np.arange(40) % 2 == 0, "test")
    lengths = np.full(40, 50)
    lengths[0] = get_preset("auto").min_length - 1  # too short to mine
    miner = get_preset("auto")
    picked = stream.calibration_episodes(labels, lengths, miner, limit=100)
    assert picked == list(range(2, 40, 2))
    capped = stream.calibration_episodes(labels, lengths, miner, limit=5)
    assert capped == [2, 10, 20, 30, 38] and len(set(capped)) == 5
    assert stream.calibration_episodes(labels, lengths, get_preset("paper")) == []


def test_discrete_columns_streamed_equal_whole():
    rng = np.random.default_rng(0)
    values = np.stack([rng.normal(size=300), rng.choice([-1.0, 1.0], 300), rng.choice([0.0, 0.5, 1.0], 300),
                       rng.choice([0.0, 1.0, 2.0, 3.0], 300)], 1)
    chunks = [values[a:a + 37] for a in range(0, 300, 37)]
    assert discrete_columns_of(chunks, 4) == infer_discrete_columns(values) == [1, 2]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    root = tmp_path_factory.mktemp("syn") / "syn"
    out = write_synthetic_pairs(root, "local/syn", pairs=9, seed=7, dim=6, adim=3, lengths=(50, 70), progress=False)
    return root, out["labels"]


def test_state_curation_reads_episodes_not_the_whole_dataset(synthetic, tmp_path, monkeypatch):
    root, labels = synthetic

    def refuse(self, progress=False):
        raise AssertionError("the whole LeRobotDataset was loaded")

    monkeypatch.setattr(SourceDataset, "full", refuse)
    res = curate("local/syn", root, "local/out", tmp_path / "out", CurateConfig(labels=str(labels)), progress=False)
    assert res.summary["pairs"] == 9


@pytest.mark.parametrize("preset", ["auto", "paper"])
def test_output_does_not_depend_on_batch_size_or_a_cap_above_the_successes(synthetic, tmp_path, monkeypatch,
                                                                           preset):
    root, labels = synthetic
    config = CurateConfig(preset=preset, labels=str(labels))
    first = curate("local/syn", root, "local/a", tmp_path / "a", config, progress=False)
    monkeypatch.setattr(stream, "MINE_BATCH", 2)
    monkeypatch.setattr(stream, "CALIBRATION_SUCCESSES", 9)
    monkeypatch.setattr(stream, "REPORT_PAIRS", 3)
    second = curate("local/syn", root, "local/b", tmp_path / "b", config, progress=False)
    pd.testing.assert_frame_equal(first.table, second.table)
    for path in ("meta/lerobot_fork_truncation.parquet", "meta/stats.json", "data/chunk-000/file-000.parquet"):
        assert (tmp_path / "a" / path).read_bytes() == (tmp_path / "b" / path).read_bytes(), path
    if preset == "auto":  # a cap below the successes calibrates on fewer, and says so
        monkeypatch.setattr(stream, "CALIBRATION_SUCCESSES", 4)
        third = curate("local/syn", root, "local/c", tmp_path / "c", config, progress=False)
        assert third.summary["calibration"] != first.summary["calibration"]


def test_the_write_holds_no_per_pair_bookkeeping_but_the_table_and_the_plan(synthetic, tmp_path, monkeypatch):
    """Records, fork summaries and the rule's pairs are let go before the write: what it holds per episode is the
    truncation table and the curated episodes' arrays (streaming module doc)."""
    import gc

    import lerobot_fork.datasets.lerobot_writer as writer
    from lerobot_fork.core.forks import ForkSummary
    from lerobot_fork.core.rules import FailureFork
    from lerobot_fork.curation.records import EpisodeRecords

    root, labels = synthetic
    real, seen = writer.write_lerobot_dataset, {}

    def write(*args, **kwargs):
        gc.collect()
        objects = gc.get_objects()
        seen["summaries"] = sum(isinstance(o, ForkSummary) for o in objects)
        seen["rule pairs"] = sum(isinstance(o, FailureFork) for o in objects)
        seen["records"] = sum(isinstance(o, EpisodeRecords) for o in objects)
        return real(*args, **kwargs)

    monkeypatch.setattr(writer, "write_lerobot_dataset", write)
    res = curate("local/syn", root, "local/out", tmp_path / "out", CurateConfig(labels=str(labels)), progress=False)
    assert res.summary["pairs"] == 9 and res.summary["episodes_out"] > 0
    assert seen == {"summaries": 0, "rule pairs": 0, "records": 0}


def test_mining_holds_per_episode_bookkeeping_as_arrays(synthetic, tmp_path, monkeypatch):
    """While mining runs, what is per episode is arrays: the labels and the scan's flags are not dicts keyed by
    episode, and no list holds a record dict or an index per episode (curation/records.py). Fails on 13687ab."""
    import gc

    root, labels = synthetic
    n, real, found = 18, stream.mine_in_batches, {}

    def census(*args, **kwargs):
        gc.collect()
        objects = gc.get_objects()
        # (gc does not list a dict of ints and bools: the labels and the scan's flags are looked at directly)
        found["per-episode dicts"] = [type(o.success).__name__ for o in objects if isinstance(o, Labels)] + [
            type(v).__name__ for o in objects if isinstance(o, stream.Scan) for v in o.flags.values()]
        found["per-episode dicts"] = [t for t in found["per-episode dicts"] if t != "ndarray"]
        found["per-episode lists"] = [  # [episode] or [record dict]
            type(o[0]).__name__ for o in objects if isinstance(o, list) and len(o) == n
            and ((o == list(range(n)) and all(type(v) is int for v in o))
                 or all(isinstance(v, dict) and "episode_index" in v for v in o))]
        return real(*args, **kwargs)

    monkeypatch.setattr(stream, "mine_in_batches", census)
    res = curate("local/syn", root, "local/out", tmp_path / "out", CurateConfig(labels=str(labels)), progress=False)
    assert res.summary["episodes_in"] == n
    assert found == {"per-episode dicts": [], "per-episode lists": []}


def _pair_like(v) -> bool:
    """A fork summary, or a (pair id, success, failure, distance) tuple."""
    from lerobot_fork.core.forks import ForkSummary

    return isinstance(v, ForkSummary) or (isinstance(v, tuple) and len(v) == 4
                                          and all(type(x) is int for x in v[:3]))


def test_pairs_and_forks_are_columns_from_pairing_to_the_table(synthetic, tmp_path, monkeypatch):
    """From the pairs to the truncation table, what is per pair is arrays (PairColumns, ForkTable, FailureForks):
    no tuple, fork summary or rule pair object each, and the initial states are let go once paired. Fails on
    37ff475 (a list of usable pair tuples, a dict of ForkSummary, a FailureFork per train pair)."""
    import gc

    import lerobot_fork.curation.curate as curate_module
    from lerobot_fork.core.forks import ForkSummary, ForkTable
    from lerobot_fork.core.rules import FailureFork
    from lerobot_fork.curation.pairs import PairColumns
    from lerobot_fork.curation.records import EpisodeRecords

    root, labels = synthetic
    real, found = curate_module.truncation_table, {}

    def census(records, lengths, pairs, forks, *args, **kwargs):
        gc.collect()
        objects = gc.get_objects()
        found["types"] = (type(pairs).__name__, type(forks).__name__)
        found["objects"] = sum(isinstance(o, (ForkSummary, FailureFork)) for o in objects)
        found["per-pair"] = [type(o).__name__ for o in objects if isinstance(o, (list, dict)) and len(o) == 9
                             and all(_pair_like(v) for v in (o.values() if isinstance(o, dict) else o))]
        found["states"] = [o.init_state for o in objects if isinstance(o, EpisodeRecords)]
        return real(records, lengths, pairs, forks, *args, **kwargs)

    monkeypatch.setattr(curate_module, "truncation_table", census)
    res = curate("local/syn", root, "local/out", tmp_path / "out", CurateConfig(labels=str(labels)), progress=False)
    assert res.summary["pairs"] == 9
    assert found == {"types": (PairColumns.__name__, ForkTable.__name__), "objects": 0, "per-pair": [],
                     "states": [None]}


def test_the_curated_episodes_repeat_each_source_episode_its_multiplicity():
    from lerobot_fork.curation.curate import CuratedEpisodes

    table = pd.DataFrame({"episode_index": [0, 1, 2, 3], "keep_len": [5, 0, 7, 9], "multiplicity": [1, 0, 2, 1]})
    plan = CuratedEpisodes.of(table)
    assert list(plan) == [(0, 5, 0), (2, 7, 0), (2, 7, 1), (3, 9, 0)] and len(plan) == 4
    assert plan.kept() == [(0, 5), (2, 7), (2, 7), (3, 9)]
    assert all(type(v) is int for v in next(iter(plan)))


def test_the_scan_keeps_first_frames_not_whole_episodes(synthetic):
    """A first frame kept as a view of its episode would keep every episode's frames alive."""
    from lerobot_fork.curation.engines import LocalEngine
    from lerobot_fork.curation.roles import column_roles
    from lerobot_fork.datasets.source import open_source_metadata

    root, _ = synthetic
    source = open_source_metadata("local/syn", root, progress=False)
    inputs = stream.EpisodeInputs(source, column_roles(source), CurateConfig())
    scan = stream.scan(LocalEngine(), lambda: inputs, inputs, range(source.meta.total_episodes), progress=False)
    assert scan.first_states.shape == (source.meta.total_episodes, 6) and scan.first_states.base is None
    for ep in (0, source.meta.total_episodes - 1):
        np.testing.assert_array_equal(scan.first_states[ep], inputs.raw(ep)[0][0])
    assert not [c for c in source.meta.episodes.column_names if c.startswith("stats/")]


def test_the_scan_infers_the_discrete_columns_as_the_roles_do(tmp_path):
    """Discrete action columns found by the scan (in parts, merged) equal column_roles' own inference."""
    from lerobot_fork.curation.engines import LocalEngine
    from lerobot_fork.curation.roles import MAX_DISCRETE_VALUES, PENDING, column_roles
    from lerobot_fork.datasets.source import open_source_metadata
    from lerobot_fork.testing import write_plain_lerobot_dataset

    write_plain_lerobot_dataset(tmp_path / "p", pairs=4, seed=2, labels="next.success")
    source = open_source_metadata("local/plain", tmp_path / "p", progress=False)
    direct = column_roles(source)
    deferred = column_roles(source, defer_discrete=True)
    assert deferred.source["discrete_actions"] == PENDING and deferred.discrete_action_columns == ()
    inputs = stream.EpisodeInputs(source, deferred, CurateConfig())
    scan = stream.scan(LocalEngine(), lambda: inputs, inputs, range(source.meta.total_episodes),
                       max_distinct=MAX_DISCRETE_VALUES, part=3, progress=False)
    assert deferred.with_discrete(scan.discrete) == direct
    assert direct.discrete_action_columns  # the plain dataset has a gripper command: the check can fail
