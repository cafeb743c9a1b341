"""Development only (issue 13, session 24): auto with per-phase component units. Each divergence component's unit is
the null's `quantile` among the frames aligned to the same phase of the success (the aligned success frame lo(i)
over its length, in `bins` bins) instead of over all frames: where successes agree (a transport) a smaller
difference counts, where they differ (a grasp, a pause) a larger one. The CUSUM height is the null's quantile of
that e. bins 1 is auto.

    .venv/bin/python scripts/dev/auto_phase_units.py outputs/ds/scripted_mixed_s0 ... --bins 1 5 10
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

from lerobot_fork.core import auto as A
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

CONT, DISC = np.arange(6, dtype=np.int64), np.array([6], np.int64)


def phase_of(lo, ts, bins):
    return np.minimum((lo / max(ts - 1, 1) * bins).astype(np.int64), bins - 1)


def comps(cal, cfg, os_, as_, of_, af_):
    return A.pair_components(cal.project(os_), as_, cal.project(of_), af_, cal.obs_scale, cal.act_scale, CONT, DISC,
                             cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance, cfg.start_frames)


def e_of(c, ph, units):
    u = units[ph]  # [T, 4]
    return np.where(u > 0, c / np.where(u > 0, u, 1.0), 0.0).max(axis=1)


def run(data, bins, settings):
    cfg = A.AutoConfig(**settings)
    succ = sorted({s for _, s, _ in data["pairs"]})
    obs, act = data["obs"], data["act"]
    cal = A.calibrate([(obs[s], act[s]) for s in succ], CONT, DISC, cfg)
    partner = cal.extra["partners"]
    null = []
    for k, s in enumerate(succ):
        p = succ[partner[k]]
        c, lo, _ = comps(cal, cfg, obs[p], act[p], obs[s], act[s])
        null.append((c, phase_of(lo, len(obs[p]), bins)))
    allc = np.concatenate([c for c, _ in null])
    allp = np.concatenate([p for _, p in null])
    units = np.zeros((bins, 4))
    for b in range(bins):
        sel = allc[allp == b] if np.any(allp == b) else allc
        units[b] = np.maximum(np.quantile(sel, cfg.quantile, axis=0), 1e-9)
    units[:, 2] = np.maximum(units[:, 2], 0.5)
    maxima = np.array([A.cusum_max(e_of(c, p, units)) for c, p in null])
    height = max(float(np.quantile(maxima, 1.0 - cfg.false_alarm, method="higher")), 1.0)
    rows = []
    for pid, s, f in data["pairs"]:
        c, lo, _ = comps(cal, cfg, obs[s], act[s], obs[f], act[f])
        tau, _ = A.cusum_alarm(e_of(c, phase_of(lo, len(obs[s]), bins), units), height, cal.rejoin_frames)
        rec = data["records"][f]
        rows.append((rec.get("failure_mode"), int(tau) - rec["command_fork"]))
    return height, summarize_errors(np.array([e for _, e in rows]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--bins", type=int, nargs="+", default=[1, 5, 10])
    ap.add_argument("--space", default="state", choices=["state", "latent", "hybrid"])
    ap.add_argument("--set", nargs="*", default=[])
    args = ap.parse_args()
    settings = {kv.split("=")[0]: (float if "." in kv else int)(kv.split("=")[1]) for kv in args.set}
    for root in args.roots:
        data = load(root, args.space)
        for bins in args.bins:
            height, d = run(data, bins, settings)
            print(f"{root.name:34s} bins {bins:2d} height {height:6.2f} within 8 {d['within_8']:.2f} late > 8 "
                  f"{d['late_8']:.2f} median {d['median_abs']:4.1f} worst {d['worst_early']:4d} / {d['worst_late']:3d}",
                  flush=True)


if __name__ == "__main__":
    main()
