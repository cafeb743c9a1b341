"""Development probe (issue 13): does auto's null widen with how far apart its partners start, and what does a
sparser set of successes (farther partners, a wider null: the operator family's case) do to its forks?
Development files only.

    .venv/bin/python scripts/dev/auto_null_distance.py outputs/ds/scripted_mixed_s7 outputs/ds/scripted_mixed_s8 \
        --keep 1.0 0.5 0.25 --reps 3

For each file: the Spearman correlation over null pairs between their start distance (in column spreads, the
partner rule's metric) and the null pair's CUSUM maximum and 92.5 % quantile of e; the pairs' own start
distance beside the null partners'; then the forks when the null is calibrated on a random share of the
successes (every failure still against its own success).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

DIR, DISC = (0, 1, 2, 3, 4, 5), (6,)


def start_distances(data, cfg):
    from lerobot_fork.core.auto import column_scales, start_state

    succ = sorted({s for _, s, _ in data["pairs"]})
    spread = column_scales(np.concatenate([data["obs"][s] for s in succ]))
    st = {k: start_state(np.ascontiguousarray(v, np.float64), cfg.start_frames) / spread
          for k, v in data["obs"].items()}
    return succ, st


def evaluate(data, cal, cfg, pairs):
    from lerobot_fork.core.auto import detect
    from lerobot_fork.evaluation.fork_accuracy import summarize_errors

    err = []
    for _, s, f in pairs:
        tau = detect(data["obs"][s], data["act"][s], data["obs"][f], data["act"][f], cal, DIR, DISC, cfg)[0]
        err.append(tau - data["records"][f]["command_fork"])
    return summarize_errors(np.array(err))


def main():
    from lerobot_fork.core.auto import AutoConfig, calibrate, cusum_max, divergence, pair_components

    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--keep", type=float, nargs="*", default=[1.0, 0.5, 0.25])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    cfg = AutoConfig()
    for root in args.roots:
        data = load(root)
        succ, st = start_distances(data, cfg)
        cal = calibrate([(data["obs"][s], data["act"][s]) for s in succ], DIR, DISC, cfg)
        partner = cal.extra["partners"]
        d_null = np.array([np.linalg.norm(st[succ[k]] - st[succ[partner[k]]]) for k in range(len(succ))])
        cmax, q = [], []
        for k in range(len(succ)):
            a, b = succ[partner[k]], succ[k]
            comp = pair_components(data["obs"][a], data["act"][a], data["obs"][b], data["act"][b], cal.obs_scale,
                                   cal.act_scale, np.asarray(DIR), np.asarray(DISC), cfg.action_eps, cfg.tolerance,
                                   cfg.discrete_tolerance, cfg.start_frames)[0]
            e = divergence(comp, cal.unit, cfg.smooth_width)
            cmax.append(cusum_max(e))
            q.append(np.quantile(e, cfg.quantile))
        d_pair = np.array([np.linalg.norm(st[f] - st[s]) for _, s, f in data["pairs"]])
        print(f"{root.name}: height {cal.height:.2f}; start distance null median {np.median(d_null):.2f} "
              f"(IQR {np.percentile(d_null, 25):.2f}-{np.percentile(d_null, 75):.2f}), pairs median "
              f"{np.median(d_pair):.2f}; Spearman(distance, CUSUM max) {spearmanr(d_null, cmax)[0]:+.2f}, "
              f"(distance, e q{cfg.quantile}) {spearmanr(d_null, q)[0]:+.2f}")
        rng = np.random.default_rng(0)
        for keep in args.keep:
            reps = 1 if keep >= 1.0 else args.reps
            for r in range(reps):
                sub = succ if keep >= 1.0 else sorted(rng.choice(succ, max(2, round(keep * len(succ))),
                                                                 replace=False))
                c = calibrate([(data["obs"][s], data["act"][s]) for s in sub], DIR, DISC, cfg)
                out = evaluate(data, c, cfg, data["pairs"])
                print(f"  keep {keep:4.2f} rep {r}: height {c.height:6.2f} units "
                      f"{np.round(c.unit, 3).tolist()} w8 {out['within_8']:.2f} late8 {out['late_8']:.2f} "
                      f"worst late {out['worst_late']:3d} worst early {out['worst_early']:4d}")


if __name__ == "__main__":
    main()
