"""Seed-level statistics of a sweep (paper Sec. IV and Appendix F): per-method tables with 95 % confidence
intervals over runs (Tables I, III) and paired comparisons on matched runs (two-sided paired t-test, delta,
wins/losses/ties on strict paired deltas; Table II). The independent unit is a matched split/train run; rollouts
are never treated as samples. scipy provides the t distribution and the paired test."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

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
        if len(seeds) > 1 and np.any(d != d[0]):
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
