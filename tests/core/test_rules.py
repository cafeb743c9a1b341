from collections import Counter

import numpy as np
import pytest

from lerobot_fork.core import FailureFork, apply_rule
from lerobot_fork.errors import ForkError


def _pairs(n=12, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        ls, lf = int(rng.integers(100, 150)), int(rng.integers(60, 100))
        out.append(FailureFork(k, f"s{k}", f"f{k}", ls, lf, int(rng.integers(12, lf))))
    return out


def _fail_keep(cur):
    d = cur.as_dict()
    return np.array([d[f"f{k}"][0] for k in range(len(d) // 2)])


def test_cop_all_success():
    p = _pairs()
    cop, full, succ = apply_rule("cop_prefix", p), apply_rule("bc_all", p), apply_rule("bc_success", p)
    assert _fail_keep(cop).tolist() == [q.keep_len for q in p]
    assert _fail_keep(full).tolist() == [q.failure_len for q in p]
    assert _fail_keep(succ).tolist() == [0] * len(p)
    for cur in (cop, full, succ):
        d = cur.as_dict()
        assert all(d[q.success] == (q.success_len, 1) for q in p)
    assert succ.as_dict()["f0"] == (0, 0)


def test_shuffled_keeps_the_multiset_of_lengths():
    p = _pairs(30)
    for seed in range(5):
        shuf = _fail_keep(apply_rule("shuffled_prefix", p, seed=seed))
        assert Counter(shuf.tolist()) == Counter(q.keep_len for q in p)
        assert all(k <= q.failure_len for k, q in zip(shuf, p))
    assert not np.array_equal(_fail_keep(apply_rule("shuffled_prefix", p, seed=0)), [q.keep_len for q in p])


def test_equal_transitions_matches_budget_within_one_episode():
    p = _pairs(20)
    cop = apply_rule("cop_prefix", p)
    eq = apply_rule("bc_success_equal_transitions", p, seed=1)
    longest = max(q.success_len for q in p)
    assert 0 <= cop.transitions - eq.transitions < longest
    assert _fail_keep(eq).sum() == 0 and eq.multiplicity[: len(p)].max() >= 2


def test_late_k_midpoint_global_median_mismatched():
    p = _pairs()
    late = _fail_keep(apply_rule("late+16", p))
    assert late.tolist() == [min(q.failure_len, q.keep_len + 16) for q in p]
    assert _fail_keep(apply_rule("late_k", p, k=3)).tolist() == [min(q.failure_len, q.keep_len + 3) for q in p]
    mid = _fail_keep(apply_rule("midpoint_prefix", p))
    assert mid.tolist() == [max(12, q.failure_len // 2) for q in p]
    med = int(np.rint(np.median([q.keep_len for q in p])))
    assert _fail_keep(apply_rule("global_median_prefix", p)).tolist() == [min(q.failure_len, med) for q in p]
    mis = _fail_keep(apply_rule("mismatched_fork_prefix", p))
    assert mis.tolist() == [min(q.failure_len, p[k - 1].keep_len) for k, q in enumerate(p)]


def test_unknown_rule_and_bad_keep():
    with pytest.raises(ForkError, match="unknown rule"):
        apply_rule("nope", _pairs())
    with pytest.raises(ForkError, match="keep_len"):
        apply_rule("cop_prefix", [FailureFork(0, "s", "f", 10, 10, 11)])


BAD_RULES = ["late+-5", "late+-100", "late+abc", "late+", "late+1.5", "late+ 3", "late+²", "late+" + "9" * 20,
             "late+9223372036854775808", "Cop_Prefix", "late", ""]


@pytest.mark.parametrize("rule", BAD_RULES)
def test_bad_rule_is_refused_by_name(rule):
    from lerobot_fork.core.rules import parse_rule

    with pytest.raises(ForkError, match="rule") as err:
        parse_rule(rule)
    assert err.value.key == "rule" and repr(rule) in str(err.value)
    with pytest.raises(ForkError):
        apply_rule(rule, _pairs(2))


def test_late_k_bounds_and_canonical_name():
    from lerobot_fork.core.rules import MAX_LATE_K, canonical_rule

    p = _pairs()
    assert _fail_keep(apply_rule("late+0", p)).tolist() == [q.keep_len for q in p]
    huge = _fail_keep(apply_rule(f"late+{MAX_LATE_K}", p))  # no int64 overflow: clipped to the failure
    assert huge.tolist() == [q.failure_len for q in p] and (huge >= 0).all()
    assert canonical_rule("late+016") == "late+16" and canonical_rule("late+0") == "late+0"
    with pytest.raises(ForkError, match="K >= 0"):
        apply_rule("late_k", p, k=-5)


@pytest.mark.parametrize("rule", ["cop_prefix", "bc_all", "bc_success", "bc_success_equal_transitions",
                                  "midpoint_prefix", "shuffled_prefix", "global_median_prefix",
                                  "mismatched_fork_prefix", "late+5"])
@pytest.mark.parametrize("ids", ["strings", "ints"])
def test_the_rules_curate_the_same_from_columns_as_from_pair_objects(rule, ids):
    from lerobot_fork.core import FailureForks

    p = _pairs(9, seed=4)
    if ids == "ints":
        p = [FailureFork(q.pair_id, 2 * q.pair_id, 2 * q.pair_id + 1, *(q.success_len, q.failure_len, q.keep_len))
             for q in p]
    columns = FailureForks.of(p)
    assert columns.success.dtype == (object if ids == "strings" else np.int64) and len(columns) == 9
    a, b = apply_rule(rule, p, seed=3), apply_rule(rule, columns, seed=3)
    assert a.episodes == b.episodes and [type(e) for e in b.episodes] == [type(e) for e in a.episodes]
    np.testing.assert_array_equal(a.keep, b.keep)
    np.testing.assert_array_equal(a.multiplicity, b.multiplicity)
    bad = FailureForks(columns.pair_id, columns.success, columns.failure, columns.success_len, columns.failure_len,
                       columns.failure_len + np.arange(9) // 8)  # the last pair keeps more than it has
    with pytest.raises(ForkError, match="pair 8: keep_len"):
        apply_rule(rule, bad)
