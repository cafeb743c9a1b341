"""Development only (issue 13, session 24): does comparing a failure with several nearby successes, not only its
own, date forks better? Per failure frame e(i) = the smallest over references r of e_r(i), the references being the
pair's own success and the k - 1 successes nearest to it by start; the null compares each success with its k
nearest other successes the same way, and the CUSUM height is the null's quantile of that smaller e. Units (the
per-column and per-component null quantiles) are auto's, from the nearest partner alone. k = 1 is auto.

    .venv/bin/python scripts/dev/auto_multiref.py outputs/ds/scripted_mixed_s0 --k 1 2 3
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load


def neighbours(starts, scale, k):
    x = starts / scale
    d = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    return np.argsort(d, axis=1, kind="stable")[:, :k]


def e_against(data, cal, cfg, ref, f, dir_cols, disc_cols):
    from lerobot_fork.core.auto import divergence, pair_components

    comp = pair_components(data["obs"][ref], data["act"][ref], data["obs"][f], data["act"][f], cal.obs_scale,
                           cal.act_scale, dir_cols, disc_cols, cfg.action_eps, cfg.tolerance,
                           cfg.discrete_tolerance, cfg.start_frames)[0]
    return divergence(comp, cal.unit, cfg.smooth_width)


def run(data, k, settings, dir_cols, disc_cols, combine="min"):
    from lerobot_fork.core.auto import AutoConfig, calibrate, cusum_alarm, cusum_max, start_state
    from lerobot_fork.evaluation.fork_accuracy import summarize_errors

    cfg = AutoConfig(**settings)
    succ = sorted({s for _, s, _ in data["pairs"]})
    cal = calibrate([(data["obs"][s], data["act"][s]) for s in succ], dir_cols, disc_cols, cfg)
    spread = np.concatenate([data["obs"][s] for s in succ])
    from lerobot_fork.core.auto import column_scales

    starts = np.stack([start_state(np.ascontiguousarray(data["obs"][s], np.float64), cfg.start_frames) for s in succ])
    nb = neighbours(starts, column_scales(spread), max(k, 1))
    pick = np.min if combine == "min" else np.median
    height = cal.height
    if k > 1:
        maxima = []
        for a, s in enumerate(succ):
            es = [e_against(data, cal, cfg, succ[b], s, dir_cols, disc_cols) for b in nb[a, :k]]
            maxima.append(cusum_max(pick(np.stack(es), axis=0)))
        height = max(float(np.quantile(maxima, 1.0 - cfg.false_alarm, method="higher")), 1.0)
    index = {s: a for a, s in enumerate(succ)}
    rows = []
    for pid, s, f in data["pairs"]:
        refs = [s] + [succ[b] for b in nb[index[s], :k - 1]]
        e = pick(np.stack([e_against(data, cal, cfg, r, f, dir_cols, disc_cols) for r in refs]), axis=0)
        tau, fb = cusum_alarm(e, height, cal.rejoin_frames)
        rec = data["records"][f]
        rows.append((pid, rec.get("failure_mode"), int(tau), rec["command_fork"], fb))
    err = np.array([r[2] - r[3] for r in rows])
    out = {"all": summarize_errors(err)}
    for m in sorted({r[1] for r in rows}):
        out[m] = summarize_errors(np.array([r[2] - r[3] for r in rows if r[1] == m]))
    return height, rows, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--k", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--combine", default="min", choices=["min", "median"])
    ap.add_argument("--space", default="state", choices=["state", "latent"])
    ap.add_argument("--misses", action="store_true")
    ap.add_argument("--set", nargs="*", default=[])
    args = ap.parse_args()
    settings = {kv.split("=")[0]: (float if "." in kv else int)(kv.split("=")[1]) for kv in args.set}
    dir_cols, disc_cols = np.arange(6, dtype=np.int64), np.array([6], np.int64)
    for root in args.roots:
        data = load(root, args.space)
        for k in args.k:
            height, rows, out = run(data, k, settings, dir_cols, disc_cols, args.combine)
            d = out["all"]
            print(f"{root.name:34s} k={k} height {height:6.2f} med={d['median_abs']:4.1f} w8={d['within_8']:.2f} "
                  f"late8={d['late_8']:.2f} worst_late={d['worst_late']:3d} worst_early={d['worst_early']:4d}", flush=True)
            if args.misses:
                for pid, mode, tau, truth, fb in rows:
                    if abs(tau - truth) > 8:
                        print(f"    pair {pid} {mode} tau {tau} truth {truth} err {tau - truth} fallback {fb}")


if __name__ == "__main__":
    main()
