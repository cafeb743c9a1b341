import numpy as np
import pytest

from lerobot_fork.core import build_pair_manifest, split_pairs
from lerobot_fork.errors import ForkError


def test_optimal_assignment_beats_greedy():
    # greedy nearest-first would pair s0-f0 (0.1) and leave s1-f1 at 10; optimal pairs s0-f1, s1-f0
    s = np.array([[0.0], [1.0]])
    f = np.array([[0.1], [-1.0]])
    m = build_pair_manifest(s, f, ["s0", "s1"], ["f0", "f1"], max_distance=5)
    assert {(p.success, p.failure) for p in m.pairs} == {("s0", "f1"), ("s1", "f0")}
    assert sorted(round(p.distance, 6) for p in m.pairs) == [0.9, 1.0]


def test_far_pairs_and_leftovers_are_reported_unpaired():
    s = np.array([[0.0, 0.0], [10.0, 0.0]])
    f = np.array([[0.0, 0.0], [0.0, 50.0], [7.0, 7.0]])
    m = build_pair_manifest(s, f, max_distance=1.0)
    assert [(p.success, p.failure) for p in m.pairs] == [(0, 0)]
    reasons = {(e, role) for e, role, _ in m.unpaired}
    assert (1, "success") in reasons and len(m.unpaired) == 3
    assert m.largest_distance == 0.0


def test_bad_initial_states():
    with pytest.raises(ForkError, match="NaN"):
        build_pair_manifest(np.array([[np.nan]]), np.array([[0.0]]), ["demo_3"], ["demo_4"])
    with pytest.raises(ForkError, match="size"):
        build_pair_manifest(np.zeros((1, 2)), np.zeros((1, 3)))


def test_splits_are_seeded_disjoint_and_pair_level():
    ids = list(range(100))
    for n in (20, 50, 80):
        train, held = split_pairs(ids, n, seed=3)
        assert len(train) == n and set(train).isdisjoint(held) and sorted(train + held) == ids
    assert split_pairs(ids, 50, 1) == split_pairs(ids, 50, 1)
    assert split_pairs(ids, 50, 1) != split_pairs(ids, 50, 2)
    # nested in the permutation: the 20-pair split is inside the 50-pair split of the same seed
    assert set(split_pairs(ids, 20, 7)[0]) <= set(split_pairs(ids, 50, 7)[0])
    with pytest.raises(ForkError):
        split_pairs(ids, 101, 0)
    with pytest.raises(ForkError, match="duplicate"):
        split_pairs([1, 1, 2], 1, 0)
