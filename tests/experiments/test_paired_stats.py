import doctest

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments import stats
from lerobot_fork.experiments.stats import (
    ROLLOUT_PAIRED_COLUMNS,
    mcnemar_exact,
    paired_bootstrap,
    paired_comparison,
    paired_outcomes,
    rollout_paired_comparisons,
)

SPLITS, STATES = 5, 50


def _synthetic(effect: float, shared: bool, seed: int = 0):
    """{(split_seed, rollout_seed): success} for A and B; B's rate varies by split seed; A's is `effect` higher.
    shared: both methods see the same latent difficulty u of a state (paired), else independent draws."""
    rng = np.random.default_rng(seed)
    a, b = {}, {}
    for s in range(SPLITS):
        p_b = 0.4 + 0.1 * s  # 0.4 .. 0.8
        u_b = rng.random(STATES)
        u_a = u_b if shared else rng.random(STATES)
        for i in range(STATES):
            a[(s, 100_000 + i)] = int(u_a[i] < p_b + effect)
            b[(s, 100_000 + i)] = int(u_b[i] < p_b)
    return a, b


def test_known_effect_is_covered_and_significant():
    a, b = _synthetic(0.15, shared=True)
    r = paired_bootstrap(a, b, resamples=4000, seed=1)
    assert r.pairs == SPLITS * STATES and r.split_seeds == SPLITS
    assert r.delta == pytest.approx(np.mean([a[k] - b[k] for k in a]))
    assert r.ci_low < 0.15 < r.ci_high and r.ci_low > 0
    assert r.p_value < 0.01
    assert mcnemar_exact(a, b).p_value < 0.01


def test_no_effect_has_large_p_and_covers_zero():
    a, b = _synthetic(0.0, shared=False)
    r = paired_bootstrap(a, b, resamples=4000, seed=1)
    assert r.ci_low < 0 < r.ci_high
    assert r.p_value > 0.2
    assert mcnemar_exact(a, b).p_value > 0.2


def test_identical_methods():
    a, _ = _synthetic(0.0, shared=True)
    r = paired_bootstrap(a, dict(a), resamples=500)
    assert (r.delta, r.ci_low, r.ci_high, r.p_value) == (0.0, 0.0, 0.0, 1.0)
    m = mcnemar_exact(a, dict(a))
    assert (m.a_only, m.b_only, m.p_value) == (0, 0, 1.0)


def test_bootstrap_is_deterministic_given_its_seed():
    a, b = _synthetic(0.05, shared=True)
    assert paired_bootstrap(a, b, resamples=2000, seed=3) == paired_bootstrap(a, b, resamples=2000, seed=3)
    # the summary is coarse (quantiles of a discrete distribution); the resampled deltas themselves differ by seed
    x, y, s = paired_outcomes(a, b)
    draws = [stats._cluster_bootstrap(x - y, s, 500, np.random.default_rng(k)) for k in (3, 3, 4)]
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])


def test_arrays_and_mappings_agree():
    a, b = _synthetic(0.1, shared=True)
    keys = sorted(a)
    x, y, s = [a[k] for k in keys], [b[k] for k in keys], [k[0] for k in keys]
    assert paired_bootstrap(x, y, s, resamples=1000, seed=2) == paired_bootstrap(a, b, resamples=1000, seed=2)


def test_bootstrap_resamples_split_seeds():
    # seed 0: A wins every state, seeds 1-2: no difference. Pooling the 150 pairs as independent would give a CI
    # of about +-0.08; resampling seeds first also draws 0 or 3 copies of seed 0 (deltas 0 and 1)
    a = {(s, i): 1 for s in range(3) for i in range(50)}
    b = {(s, i): int(s > 0) for s in range(3) for i in range(50)}
    r = paired_bootstrap(a, b, resamples=4000, seed=0)
    assert r.delta == pytest.approx(1 / 3)
    assert r.ci_low == 0.0 and r.ci_high == 1.0
    assert r.p_value > 0.05  # 1/27 of the resamples hold no copy of seed 0
    assert mcnemar_exact(a, b).p_value < 1e-10  # pooled: looks decisive


def test_missing_pair_is_an_error_naming_it():
    a, b = _synthetic(0.1, shared=True)
    del b[(2, 100_007)]
    with pytest.raises(ForkError, match=r"missing from B: \(2, 100007\); missing from A: none"):
        paired_bootstrap(a, b)
    with pytest.raises(ForkError, match="missing from B"):
        mcnemar_exact(a, b)
    with pytest.raises(ForkError, match="split_seeds"):
        paired_outcomes([1, 0], [0, 0])
    with pytest.raises(ForkError, match="0/1"):
        paired_outcomes([1, 0.5], [0, 0], [0, 0])


def test_mcnemar_matches_a_hand_computation():
    # 2x2 table over 12 pairs: both succeed 2, A only 7, B only 2, both fail 1
    x = [1] * 2 + [1] * 7 + [0] * 2 + [0]
    y = [1] * 2 + [0] * 7 + [1] * 2 + [0]
    r = mcnemar_exact(x, y, [0] * 6 + [1] * 6)
    # two-sided exact binomial, 9 discordant pairs: 2 * P(K <= 2) = 2 * (1 + 9 + 36) / 2**9
    assert (r.a_only, r.b_only) == (7, 2)
    assert r.p_value == pytest.approx(92 / 512)
    assert mcnemar_exact(y, x, [0] * 12).p_value == pytest.approx(92 / 512)


def test_doctests():
    assert doctest.testmod(stats).failed == 0


def _record(method, split_seed, train_pairs, successes, first_seed=100_000):
    eps = [{"seed": first_seed + i, "success": bool(v), "steps": 100} for i, v in enumerate(successes)]
    return {"run_id": f"n{train_pairs}_s{split_seed}_{method}", "method": method, "split_seed": split_seed,
            "train_pairs": train_pairs, "success": float(np.mean(successes)), "rollouts": len(eps), "episodes": eps}


def _records():
    rng = np.random.default_rng(5)
    recs = []
    for n in (20, 50):
        for s in range(3):
            u = rng.random(20)
            recs += [_record("CoP-prefix", s, n, u < 0.8), _record("BC-success", s, n, u < 0.5),
                     _record("BC-all", s, n, u < 0.3)]
    return recs


def test_rollout_paired_comparisons_table():
    recs = _records()
    table = rollout_paired_comparisons(recs, [("CoP-prefix", "BC-success"), ("CoP-prefix", "BC-all")],
                                       resamples=1000)
    assert list(table.columns) == ROLLOUT_PAIRED_COLUMNS
    assert table[["train_pairs", "comparison"]].values.tolist() == [
        [20, "CoP-prefix - BC-success"], [20, "CoP-prefix - BC-all"],
        [50, "CoP-prefix - BC-success"], [50, "CoP-prefix - BC-all"]]
    row = table.iloc[0]
    cop = [r for r in recs if r["train_pairs"] == 20 and r["method"] == "CoP-prefix"]
    bcs = [r for r in recs if r["train_pairs"] == 20 and r["method"] == "BC-success"]
    x = np.concatenate([[e["success"] for e in r["episodes"]] for r in cop]).astype(int)
    y = np.concatenate([[e["success"] for e in r["episodes"]] for r in bcs]).astype(int)
    assert (row.runs, row.pairs) == (3, 60)
    assert row.delta == pytest.approx((x - y).mean())
    assert (row.a_only, row.b_only) == (int(((x == 1) & (y == 0)).sum()), int(((x == 0) & (y == 1)).sum()))
    assert row.p_mcnemar == pytest.approx(sps.binomtest(int(row.a_only), int(row.a_only + row.b_only)).pvalue)
    runs = pd.DataFrame([{k: r[k] for k in ("method", "split_seed", "train_pairs", "success")} for r in recs])
    for base in ("BC-success", "BC-all"):
        t = paired_comparison(runs, "CoP-prefix", base)
        got = table[table.comparison == f"CoP-prefix - {base}"]
        assert got.p_ttest.tolist() == pytest.approx(t.p_value.tolist())
        assert got[["wins", "losses", "ties"]].values.tolist() == t[["wins", "losses", "ties"]].values.tolist()
    assert row.boot_ci95_low < row.delta < row.boot_ci95_high
    # default comparisons: every pair of methods in order of appearance
    assert rollout_paired_comparisons(recs, resamples=200).comparison.unique().tolist() == [
        "CoP-prefix - BC-success", "CoP-prefix - BC-all", "BC-success - BC-all"]


def test_rollout_paired_comparisons_drops_unshared_split_seeds_and_rejects_other_states():
    recs = [r for r in _records() if not (r["method"] == "BC-all" and r["split_seed"] == 0)]
    table = rollout_paired_comparisons(recs, [("CoP-prefix", "BC-all")], resamples=200)
    assert table.runs.tolist() == [2, 2] and table.pairs.tolist() == [40, 40]
    bad = _records()
    bad[0] = _record("CoP-prefix", 0, 20, [1] * 20, first_seed=200_000)  # other initial states
    with pytest.raises(ForkError, match=r"CoP-prefix - BC-success at 20 train pairs: .*missing from B: \(0, 200000\)"):
        rollout_paired_comparisons(bad, [("CoP-prefix", "BC-success")], resamples=200)
    with pytest.raises(ForkError, match="a second run"):
        rollout_paired_comparisons(_records() + [_records()[0]], resamples=200)


@pytest.mark.skipif(not stats.has_statsmodels(), reason="statsmodels is not installed (optional)")
def test_mixed_logit_sees_a_known_effect_and_none():
    a, b = _synthetic(0.25, shared=True)
    r = stats.mixed_logit(a, b)
    assert r.log_odds > 0 and r.ci_low > 0 and r.p_value < 0.01
    a, b = _synthetic(0.0, shared=False)
    r = stats.mixed_logit(a, b)
    assert r.ci_low < 0 < r.ci_high and r.p_value > 0.05
    table = rollout_paired_comparisons(_records(), [("CoP-prefix", "BC-all")], resamples=200, mixed=True)
    assert list(table.columns) == ROLLOUT_PAIRED_COLUMNS + stats.MIXED_COLUMNS
    assert (table.mixed_log_odds > 0).all()


def test_mixed_logit_without_statsmodels_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(stats, "has_statsmodels", lambda: False)
    with pytest.raises(ForkError, match="statsmodels"):
        stats.mixed_logit([1, 0], [0, 0], [0, 0])


def test_a_constant_difference_up_to_float_noise_has_no_t_test():
    from lerobot_fork.experiments.stats import paired_comparison

    # 0.9 - 0.5 and 0.6 - 0.2 differ in the last bit; both are a difference of 0.4 in 50-rollout success rates
    runs = pd.DataFrame({"train_pairs": [20] * 4, "split_seed": [0, 1, 0, 1], "method": ["A", "A", "B", "B"],
                         "success": [0.9, 0.6, 0.5, 0.2]})
    row = paired_comparison(runs, "A", "B").iloc[0]
    assert row.delta == pytest.approx(0.4) and np.isnan(row.p_value) and row.wins == 2
