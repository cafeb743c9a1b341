"""Episode records as columns, and the pairs made from them: the same pairs and errors from a sidecar's record
dicts as from the columns."""

import numpy as np
import pytest

from lerobot_fork.curation.labels import Labels
from lerobot_fork.curation.pairs import pair_episodes
from lerobot_fork.curation.records import EpisodeRecords
from lerobot_fork.errors import ForkError


def _dicts(success, pair_ids=None, init=None):
    init = np.arange(len(success), dtype=float)[:, None] * [1.0, -1.0] if init is None else init
    return [{"episode_index": e, "success": s, "role": "success" if s else "failure",
             "pair_id": None if pair_ids is None else pair_ids[e], "init_state": list(init[e])}
            for e, s in enumerate(success)]


def test_columns_of_labels_and_of_record_dicts_agree():
    success, pids = [True, False, False, True, True, False], [0, 0, 1, 1, 2, 2]
    first = np.random.default_rng(0).normal(size=(6, 3))
    labels = Labels(np.array(success), "labels file x.csv", np.array(pids))
    cols = EpisodeRecords.of_labels(labels, first, None)
    dicts = EpisodeRecords.of(_dicts(success, pids, first))
    for name in ("episode", "success", "pair_id", "has_pair_id", "init_state"):
        np.testing.assert_array_equal(getattr(cols, name), getattr(dicts, name))
    rec = cols[1]
    assert rec.pop("init_state") is not None and rec == {"episode_index": 1, "success": False, "role": "failure",
                                                         "pair_id": 0, "true_fork": None, "command_fork": None,
                                                         "failure_mode": None}
    assert cols.truth("true_fork") == [None] * 6
    assert pair_episodes(cols).pairs == pair_episodes(_dicts(success, pids, first)).pairs \
        == [(0, 0, 1, None), (1, 3, 2, None), (2, 4, 5, None)]


def test_sidecar_fields_win_for_the_initial_state_and_the_ground_truth():
    labels = Labels(np.array([True, False]), "sidecar")
    sidecar = {"episodes": [{"episode_index": 0, "success": True, "pair_id": 4, "init_state": [1.0, 2.0],
                             "source_demo": "demo_0"},
                            {"episode_index": 1, "success": False, "pair_id": 4, "init_state": [1.0, 2.5],
                             "true_fork": 30, "failure_mode": "toss", "source_demo": "demo_1"}]}
    rec = EpisodeRecords.of_labels(labels, np.zeros((2, 5)), sidecar)
    np.testing.assert_array_equal(rec.init_state, [[1.0, 2.0], [1.0, 2.5]])
    assert rec.pair_id.tolist() == [4, 4] and rec.has_pair_id.all()
    assert rec.truth("true_fork") == [None, 30] and rec.truth("failure_mode") == [None, "toss"]
    assert rec[1]["source_demo"] == "demo_1" and rec[1]["role"] == "failure"


@pytest.mark.parametrize("as_columns", [False, True])
def test_a_pair_id_held_by_two_successes_is_named(as_columns):
    records = _dicts([True, False, True, True, False], [3, 3, 1, 1, 2])
    with pytest.raises(ForkError, match=r"pair id 1 is held by episodes \[2, 3\] \(2 successes, 0 failures\)"):
        pair_episodes(EpisodeRecords.of(records) if as_columns else records)
    with pytest.raises(ForkError, match=r"pair id 2 is held by episodes \[4\] \(0 successes, 1 failures\)"):
        pair_episodes(_dicts([True, False, True, False, False], [3, 3, 1, 1, 2]))


def test_initial_state_pairing_and_its_errors():
    init = np.array([[0.0, 0.0], [0.01, 0.0], [5.0, 5.0], [5.0, 5.02], [9.0, 0.0]])
    pairs = pair_episodes(_dicts([True, False, True, False, False], init=init), max_distance=0.5)
    assert [(s, f) for _, s, f, _ in pairs.pairs] == [(0, 1), (2, 3)] and pairs.source == "initial states"
    assert [(e, role) for e, role, _ in pairs.unpaired] == [(4, "failure")]
    with pytest.raises(ForkError, match="--pairing ids: episodes \\[0, 1\\] have no stored pair id"):
        pair_episodes(_dicts([True, False]), mode="ids")
    ragged = _dicts([True, False])
    ragged[1]["init_state"] = [0.0]
    with pytest.raises(ForkError, match=r"initial states of different or zero size \(\[1, 2\]\)"):
        pair_episodes(ragged)
    with pytest.raises(ForkError, match="no failed episodes"):
        pair_episodes(_dicts([True, True]))


def test_pair_columns_iterate_and_index_as_pair_tuples():
    from lerobot_fork.curation.pairs import PairColumns

    tuples = [(4, 0, 1, None), (2, 3, 2, 0.5), (9, 5, 4, None)]
    cols = PairColumns.of(tuples)
    assert list(cols) == tuples and cols == tuples and len(cols) == 3 and PairColumns.of(cols) is cols
    assert cols[1] == (2, 3, 2, 0.5) and all(type(v) is int for v in cols[0][:3])
    assert list(cols[np.array([2, 0])]) == [tuples[2], tuples[0]] and list(cols[1:]) == tuples[1:]
    assert cols.pair_id.dtype == np.int64 and np.isnan(cols.distance[[0, 2]]).all()
    assert PairColumns.of([]) == [] and len(PairColumns([], [], [])) == 0
