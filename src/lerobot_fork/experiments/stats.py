"""Seed-level statistics of a sweep (paper Sec. IV and Appendix F): per-method tables with 95 % confidence
intervals over runs (Tables I, III) and paired comparisons on matched runs (two-sided paired t-test, delta,
wins/losses/ties on strict paired deltas; Table II). The independent unit is a matched split/train run; rollouts
are never treated as samples. scipy provides the t distribution and the paired test.

Below them, paired statistics over (split seed, initial state) for a small closed-loop budget: a hierarchical
bootstrap (`paired_bootstrap`), McNemar's exact test (`mcnemar_exact`) and their table over a results folder's
run records (`rollout_paired_comparisons`); which one to put weight on is noted above `PAIR_KEYS`."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from lerobot_fork.errors import ForkError

RUN_KEYS = ("split_seed", "train_pairs")


def results_table(runs: pd.DataFrame, by=("train_pairs", "method")) -> pd.DataFrame:
    """runs: one row per run with columns method, split_seed, train_pairs, success.
    -> runs, mean, std (ddof 1), min, max and the t-based 95 % CI of the mean, per `by` group."""
    rows = []
    for key, group in runs.groupby(list(by), sort=True):
        x = group["success"].to_numpy(float)
        n = len(x)
        mean = float(x.mean())
        std = float(x.std(ddof=1)) if n > 1 else float("nan")
        if n > 1 and std > 0:
            lo, hi = stats.t.interval(0.95, n - 1, loc=mean, scale=std / np.sqrt(n))
        else:
            lo = hi = mean if n > 1 else float("nan")
        rows.append({**dict(zip(by, key if isinstance(key, tuple) else (key,))), "runs": n, "mean": mean,
                     "std": std, "min": float(x.min()), "max": float(x.max()), "ci95_low": float(lo),
                     "ci95_high": float(hi)})
    return pd.DataFrame(rows)


def paired_comparison(runs: pd.DataFrame, method: str, baseline: str) -> pd.DataFrame:
    """method - baseline on runs matched by (split_seed, train_pairs), per train_pairs count."""
    out = []
    for n_train, group in runs.groupby("train_pairs", sort=True):
        a = group[group.method == method].set_index("split_seed")["success"]
        b = group[group.method == baseline].set_index("split_seed")["success"]
        seeds = sorted(set(a.index) & set(b.index))
        if not seeds:
            continue
        x, y = a.loc[seeds].to_numpy(float), b.loc[seeds].to_numpy(float)
        d = x - y
        # success rates are multiples of 1/rollouts: differences equal up to float noise are a constant
        # difference, for which the t-test is undefined (scipy would return a meaningless p near 0)
        if len(seeds) > 1 and np.ptp(d) > 1e-9:
            p = float(stats.ttest_rel(x, y).pvalue)
        else:
            p = float("nan")  # undefined for one run or a constant difference
        out.append({"train_pairs": n_train, "comparison": f"{method} - {baseline}", "runs": len(seeds),
                    "method_mean": float(x.mean()), "baseline_mean": float(y.mean()), "delta": float(d.mean()),
                    "p_value": p, "wins": int((d > 0).sum()), "losses": int((d < 0).sum()),
                    "ties": int((d == 0).sum())})
    return pd.DataFrame(out)


def paired_comparisons(runs: pd.DataFrame, comparisons) -> pd.DataFrame:
    frames = [paired_comparison(runs, m, b) for m, b in comparisons]
    frames = [f for f in frames if len(f)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def to_markdown(frame: pd.DataFrame, floatfmt: str = ".3f") -> str:
    if frame.empty:
        return "(no rows)\n"
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in frame.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, float):
                cells.append(f"{v:.3g}" if (abs(v) < 1e-3 and v != 0) else format(v, floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def results_markdown(table: pd.DataFrame, paired: pd.DataFrame) -> str:
    """results.md: the per-method table and the paired comparisons."""
    return ("# Closed-loop success per method\n\n" + to_markdown(table) +
            "\n# Paired comparisons (two-sided paired t-test on seed-level success)\n\n" + to_markdown(paired))


# --- Paired statistics over (split seed, initial state) ------------------------------------------------------
# Every method of a sweep is rolled out from the same seeded initial states (`rollout_seeds`) at each split seed,
# so two methods' rollouts pair up by (split_seed, rollout_seed). Which test to put weight on:
# - `paired_comparison` (t-test over split seeds) is the honest one about the training variance (a split draws
#   other demonstrations and another training run), but with 3-5 seeds it has 2-4 degrees of freedom: it can only
#   reach p < 0.05 for large, consistent effects.
# - `paired_bootstrap` resamples split seeds, then initial states within them: it uses the pairing of initial
#   states (the easy/hard state variance cancels) and keeps the seed structure, but treats the states of a seed as
#   exchangeable and, with 3-5 seeds, sees few distinct seed resamples, so its CI runs narrow (the percentile
#   bootstrap of a mean over S clusters has (S - 1) / S of the variance). When every seed's delta has one sign, no
#   seed resample crosses 0 and its p is bounded only by the within-seed noise (at 80 pairs of cpu_small_9k,
#   CoP - BC-all: bootstrap p 0.0002, t-test p 0.058), whereas an exact sign-flip test over S seeds cannot go
#   below 2 / 2**S (0.25 with 3 seeds, 0.0625 with 5). Put weight on the bootstrap CI for the size of an effect
#   and claim an effect when its CI is off 0 *and* it has the same sign on (nearly) every seed (`wins`/`losses`).
# - `mcnemar_exact` is exact given the pairs but pools all seeds as if the (seed, state) pairs were independent:
#   it ignores that a seed's pairs share one trained policy, so it overstates the evidence when seeds disagree.
#   Use it as a check of the direction and of the discordant counts, not as the headline p-value.
# - `mixed_logit` (only where statsmodels is installed; no dependency is added for it) models both levels, a random
#   intercept per split seed and per (seed, state), but it is statsmodels' variational Bayes fit with its default
#   priors (fixed effects N(0, 2^2)): at the ceiling (few discordant pairs) the prior, not the data, sets the
#   log-odds, and its p is a normal approximation to the posterior (cpu_small_9k at 80 pairs, CoP - Midpoint:
#   delta 0, 1 vs 1 discordant pairs, yet log-odds 0.90 +- 0.88). A cross-check, not the headline.

PAIR_KEYS = ("split_seed", "rollout_seed")


@dataclass(frozen=True)
class PairedBootstrap:
    """A - B success rate over matched (split seed, initial state) pairs and its hierarchical bootstrap."""

    delta: float  # mean over all pairs of success_a - success_b
    ci_low: float  # percentile CI of the resampled deltas (`confidence`)
    ci_high: float
    p_value: float  # two-sided: 2 x (1 + resampled deltas on the other side of 0) / (1 + resamples), at most 1
    pairs: int
    split_seeds: int
    resamples: int
    confidence: float


@dataclass(frozen=True)
class McNemar:
    """McNemar's exact test on the discordant (split seed, initial state) pairs."""

    a_only: int  # pairs where A succeeds and B fails
    b_only: int  # pairs where B succeeds and A fails
    p_value: float  # two-sided binomial test of a_only against a_only + b_only at 1/2; 1 without discordant pairs


def paired_outcomes(a, b, split_seeds=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The matched outcomes of two methods -> (x, y, split_seed), each [P], sorted by (split_seed, rollout_seed).

    a, b: mappings {(split_seed, rollout_seed): success 0/1} with the same keys (a key in one only is an error
    that names it), or two aligned arrays [P] with `split_seeds` [P], the split seed of each pair.

    >>> x, y, s = paired_outcomes({(0, 7): 1, (0, 8): 0}, {(0, 8): 1, (0, 7): 1})
    >>> x.tolist(), y.tolist(), s.tolist()
    ([1.0, 0.0], [1.0, 1.0], [0, 0])
    """
    if isinstance(a, Mapping) or isinstance(b, Mapping):
        if not (isinstance(a, Mapping) and isinstance(b, Mapping)):
            raise ForkError("paired outcomes: give two mappings {(split_seed, rollout_seed): success} or two arrays")
        if split_seeds is not None:
            raise ForkError("paired outcomes: split_seeds is only for arrays; mapping keys carry the split seed")
        only_a, only_b = sorted(set(a) - set(b)), sorted(set(b) - set(a))
        if only_a or only_b:
            raise ForkError(f"paired outcomes: (split_seed, rollout_seed) pairs missing from B: {_few(only_a)}; "
                            f"missing from A: {_few(only_b)}")
        keys = sorted(a)
        x = np.array([a[k] for k in keys], float)
        y = np.array([b[k] for k in keys], float)
        seeds = np.array([k[0] for k in keys])
    else:
        if split_seeds is None:
            raise ForkError("paired outcomes: two arrays need split_seeds, the split seed of each pair")
        x, y, seeds = np.asarray(a, float), np.asarray(b, float), np.asarray(split_seeds)
        if not (x.ndim == y.ndim == seeds.ndim == 1 and len(x) == len(y) == len(seeds)):
            raise ForkError(f"paired outcomes: a, b and split_seeds must be aligned 1-D arrays, got shapes "
                            f"{x.shape}, {y.shape}, {seeds.shape}")
    if len(x) == 0:
        raise ForkError("paired outcomes: no pairs")
    if not np.isin(x, (0, 1)).all() or not np.isin(y, (0, 1)).all():
        raise ForkError("paired outcomes: success must be 0/1 (or False/True)")
    return x, y, seeds


def _few(keys, n: int = 5) -> str:
    if not keys:
        return "none"
    return ", ".join(map(str, keys[:n])) + (f" and {len(keys) - n} more" if len(keys) > n else "")


def paired_bootstrap(a, b, split_seeds=None, *, resamples: int = 10_000, seed: int = 0,
                     confidence: float = 0.95) -> PairedBootstrap:
    """Success rate of method A minus method B, paired over (split seed, initial state), with a two-level
    (cluster) bootstrap: each resample draws the split seeds with replacement, then, within each drawn seed, its
    initial states with replacement, and takes the mean difference over all drawn pairs. Seeded: the same
    inputs and `seed` give the same result.

    a, b: as in `paired_outcomes` (mappings keyed by (split_seed, rollout_seed), or arrays and split_seeds).
    What it assumes: states within a seed are exchangeable; the seeds are a sample of splits. With 3-5 seeds the
    seed level has few distinct resamples and the CI runs narrow; read it beside `paired_comparison` (the
    per-seed t-test, 2-4 degrees of freedom), see the notes above `PAIR_KEYS`.

    >>> r = paired_bootstrap({(0, 1): 1, (0, 2): 1}, {(0, 1): 1, (0, 2): 1}, resamples=100)
    >>> r.delta, r.p_value, (r.ci_low, r.ci_high)
    (0.0, 1.0, (0.0, 0.0))
    """
    if resamples < 1 or not 0 < confidence < 1:
        raise ForkError(f"paired bootstrap: need resamples >= 1 and 0 < confidence < 1, got {resamples}, {confidence}")
    x, y, seeds = paired_outcomes(a, b, split_seeds)
    d = x - y  # [P]
    boot = _cluster_bootstrap(d, seeds, resamples, np.random.default_rng(seed))  # [B]
    delta = float(d.mean())
    tail = (1 - confidence) / 2
    lo, hi = np.quantile(boot, [tail, 1 - tail])
    if delta > 0:
        p = 2 * (1 + np.count_nonzero(boot <= 0)) / (resamples + 1)
    elif delta < 0:
        p = 2 * (1 + np.count_nonzero(boot >= 0)) / (resamples + 1)
    else:
        p = 1.0
    return PairedBootstrap(delta=delta, ci_low=float(lo), ci_high=float(hi), p_value=float(min(1.0, p)),
                           pairs=len(d), split_seeds=len(np.unique(seeds)), resamples=resamples, confidence=confidence)


def _cluster_bootstrap(d: np.ndarray, seeds: np.ndarray, resamples: int, rng: np.random.Generator) -> np.ndarray:
    """d [P], seeds [P] -> [B] mean of d over each two-level resample (split seeds, then their pairs)."""
    groups = [d[seeds == s] for s in np.unique(seeds)]  # S arrays [n_s]
    n_seeds = len(groups)
    drawn = rng.integers(0, n_seeds, size=(resamples, n_seeds))  # [B, S] which seed fills each slot
    total = np.zeros(resamples)  # [B] sum of drawn differences
    count = np.zeros(resamples)  # [B] number of drawn pairs
    for k, g in enumerate(groups):
        # the within-seed resample of seed k for every slot; only slots that drew seed k keep theirs
        sums = g[rng.integers(0, len(g), size=(resamples, n_seeds, len(g)))].sum(-1)  # [B, S]
        hit = drawn == k
        total += np.where(hit, sums, 0.0).sum(1)
        count += hit.sum(1) * len(g)
    return total / count


def mcnemar_exact(a, b, split_seeds=None) -> McNemar:
    """McNemar's exact test of A against B on the discordant (split seed, initial state) pairs: under no
    difference, a pair where exactly one method succeeds is A's with probability 1/2 (scipy.stats.binomtest).
    It pools the seeds, so it ignores that the pairs of one seed share a trained policy: a check of direction and
    counts, not the headline p-value (see the notes above `PAIR_KEYS`).

    >>> r = mcnemar_exact([1, 1, 1, 0], [0, 0, 1, 0], [0, 0, 1, 1])
    >>> r.a_only, r.b_only, r.p_value
    (2, 0, 0.5)
    """
    x, y, _ = paired_outcomes(a, b, split_seeds)
    a_only, b_only = int(((x == 1) & (y == 0)).sum()), int(((x == 0) & (y == 1)).sum())
    n = a_only + b_only
    p = float(stats.binomtest(a_only, n, 0.5).pvalue) if n else 1.0
    return McNemar(a_only=a_only, b_only=b_only, p_value=p)


@dataclass(frozen=True)
class MixedLogit:
    """A's log-odds of success over B's in a logistic model with random intercepts per split seed and per
    (split seed, initial state): statsmodels' BinomialBayesMixedGLM fitted by variational Bayes."""

    log_odds: float  # posterior mean of the method coefficient
    sd: float  # its posterior standard deviation
    ci_low: float  # log_odds -+ 1.96 sd
    ci_high: float
    p_value: float  # 2 * Phi(-|log_odds| / sd): a normal approximation, not an exact test


def has_statsmodels() -> bool:
    return importlib.util.find_spec("statsmodels") is not None


def mixed_logit(a, b, split_seeds=None) -> MixedLogit:
    """A against B in a mixed-effects logistic model over the matched (split seed, initial state) pairs of
    `paired_outcomes`: logit P(success) = b0 + b1 [method A] + u_seed + v_(seed, state). Needs statsmodels, which
    lerobot-fork does not depend on (`has_statsmodels`); see the notes above `PAIR_KEYS` on its priors."""
    if not has_statsmodels():
        raise ForkError("mixed_logit needs statsmodels, which is not installed (lerobot-fork does not depend on it)")
    from scipy import sparse
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

    x, y, seeds = paired_outcomes(a, b, split_seeds)
    n = len(x)
    endog = np.concatenate([x, y])  # [2P]: A's pairs, then B's
    exog = np.column_stack([np.ones(2 * n), np.r_[np.ones(n), np.zeros(n)]])  # [2P, 2] intercept, method A
    _, seed_idx = np.unique(seeds, return_inverse=True)  # [P]
    n_seeds = int(seed_idx.max()) + 1
    rows = np.arange(2 * n)
    cols = np.concatenate([np.tile(seed_idx, 2), n_seeds + np.tile(np.arange(n), 2)])  # seed, then pair dummy
    vc = sparse.csr_matrix((np.ones(4 * n), (np.tile(rows, 2), cols)), shape=(2 * n, n_seeds + n))  # [2P, S + P]
    ident = np.r_[np.zeros(n_seeds, int), np.ones(n, int)]  # two variance components: seed, (seed, state)
    fit = BinomialBayesMixedGLM(endog, exog, vc, ident).fit_vb()
    mean, sd = float(fit.fe_mean[1]), float(fit.fe_sd[1])
    return MixedLogit(log_odds=mean, sd=sd, ci_low=mean - 1.96 * sd, ci_high=mean + 1.96 * sd,
                      p_value=float(2 * stats.norm.sf(abs(mean) / sd)))


def rollout_outcomes(records: list[dict]) -> dict[tuple[str, int], dict[tuple[int, int], int]]:
    """Run records (`lowdim_sweep.read_runs`) -> {(method, train_pairs): {(split_seed, rollout_seed): success}}.
    A rollout seed recorded twice in one run, or a (method, train_pairs, split_seed) recorded by two runs, is an
    error naming the run."""
    out: dict[tuple[str, int], dict[tuple[int, int], int]] = {}
    for r in records:
        cell = out.setdefault((r["method"], int(r["train_pairs"])), {})
        s = int(r["split_seed"])
        if any(k[0] == s for k in cell):
            raise ForkError(f"run {r['run_id']}: a second run of {r['method']} at {r['train_pairs']} train pairs, "
                            f"split seed {s}")
        for e in r["episodes"]:
            key = (s, int(e["seed"]))
            if key in cell:
                raise ForkError(f"run {r['run_id']}: rollout seed {e['seed']} recorded twice")
            cell[key] = int(bool(e["success"]))
    return out


ROLLOUT_PAIRED_COLUMNS = ["train_pairs", "comparison", "runs", "pairs", "delta", "boot_ci95_low", "boot_ci95_high",
                          "p_bootstrap", "a_only", "b_only", "p_mcnemar", "p_ttest", "wins", "losses", "ties"]
MIXED_COLUMNS = ["mixed_log_odds", "mixed_sd", "p_mixed"]  # with mixed=True


def rollout_paired_comparisons(records: list[dict], comparisons=None, *, resamples: int = 10_000,
                               seed: int = 0, mixed: bool = False) -> pd.DataFrame:
    """The pairwise comparisons of a results folder's run records (`lowdim_sweep.read_runs`), one row per
    (method A, method B) at each train-pair count where both have runs: the mean difference over matched
    (split seed, initial state) pairs, its hierarchical bootstrap CI and p (`paired_bootstrap`), McNemar's exact
    p (`mcnemar_exact`), and the per-split-seed paired t-test p with wins/losses/ties (`paired_comparison`).

    comparisons: [(method, baseline)], e.g. `lowdim_sweep.sweep_comparisons(methods)`; None: every pair of
    methods in the order they first appear. Split seeds run by only one of the two methods are left out (as in
    `paired_comparison`, e.g. a sweep still running); within a shared split seed the initial states must match.
    mixed: also fit `mixed_logit` (statsmodels) and add MIXED_COLUMNS.
    Columns: ROLLOUT_PAIRED_COLUMNS (+ MIXED_COLUMNS)."""
    outcomes = rollout_outcomes(records)
    if comparisons is None:
        methods = list(dict.fromkeys(r["method"] for r in records))
        comparisons = [(m, b) for i, m in enumerate(methods) for b in methods[i + 1:]]
    runs = pd.DataFrame([{k: r[k] for k in ("method", "split_seed", "train_pairs", "success")} for r in records])
    rows = []
    for n_train in sorted({int(r["train_pairs"]) for r in records}):
        for m, base in comparisons:
            a, b = outcomes.get((m, n_train)), outcomes.get((base, n_train))
            if not a or not b:
                continue
            shared = {k[0] for k in a} & {k[0] for k in b}
            if not shared:
                continue
            a = {k: v for k, v in a.items() if k[0] in shared}
            b = {k: v for k, v in b.items() if k[0] in shared}
            try:
                boot = paired_bootstrap(a, b, resamples=resamples, seed=seed)
            except ForkError as err:
                raise ForkError(f"{m} - {base} at {n_train} train pairs: {err}") from err
            mc = mcnemar_exact(a, b)
            cell = runs[(runs.train_pairs == n_train) & runs.split_seed.isin(shared)]
            t = paired_comparison(cell, m, base).iloc[0]
            rows.append({"train_pairs": n_train, "comparison": f"{m} - {base}", "runs": len(shared),
                         "pairs": boot.pairs, "delta": boot.delta, "boot_ci95_low": boot.ci_low,
                         "boot_ci95_high": boot.ci_high, "p_bootstrap": boot.p_value, "a_only": mc.a_only,
                         "b_only": mc.b_only, "p_mcnemar": mc.p_value, "p_ttest": float(t.p_value),
                         "wins": int(t.wins), "losses": int(t.losses), "ties": int(t.ties)})
            if mixed:
                fit = mixed_logit(a, b)
                rows[-1].update(mixed_log_odds=fit.log_odds, mixed_sd=fit.sd, p_mixed=fit.p_value)
    return pd.DataFrame(rows, columns=ROLLOUT_PAIRED_COLUMNS + (MIXED_COLUMNS if mixed else []))
