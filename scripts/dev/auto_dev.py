"""Development harness of the `auto` detector (issue 13): cache a converted dataset's mining arrays, run the
detector with settings from the command line, print the accuracy summary. Use on development files only.

    .venv/bin/python scripts/dev/auto_dev.py outputs/ds/scripted_mixed_s0 --set quantile=0.95 false_alarm=0.05

--trace PAIR prints that pair's per-frame normalized components, e and the CUSUM S around its detected and true
forks; --partners COLS prints how far (in those observation columns, at frame 1) each success's null partner
starts from it, for the start rule in use and for frame 0 alone (docs/fork_accuracy.md, session 20).
"""

from __future__ import annotations

import argparse
import os
import pickle
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def load(root: Path, space: str = "state"):
    cache = root.parent / f".{root.name}.{space}.mining.pkl"
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    from lerobot_fork.curation.observations import mining_arrays
    from lerobot_fork.curation.pairs import pair_episodes
    from lerobot_fork.datasets.sidecar import read_sidecar
    from lerobot_fork.latent.observation_space import open_dataset

    ds = open_dataset(root, "local/x")
    sc = read_sidecar(root)
    recs = sc["episodes"]
    pairs = pair_episodes(recs).pairs
    obs, act = mining_arrays(ds, sc, space=space, encoder="random_conv" if space in ("latent", "hybrid") else None,
                             progress=False)
    data = {"obs": obs, "act": act, "pairs": [(p[0], p[1], p[2]) for p in pairs],
            "records": {r["episode_index"]: r for r in recs}}
    cache.write_bytes(pickle.dumps(data))
    return data


def run(data, settings, dir_cols=(0, 1, 2, 3, 4, 5), disc_cols=(6,), verbose=False):
    from lerobot_fork.core.auto import AutoConfig, calibrate, detect
    from lerobot_fork.evaluation.fork_accuracy import summarize_errors

    cfg = AutoConfig(**settings)
    succ = sorted({s for _, s, _ in data["pairs"]})
    cal = calibrate([(data["obs"][s], data["act"][s]) for s in succ], dir_cols, disc_cols, cfg)
    rows = []
    for pid, s, f in data["pairs"]:
        rec = data["records"][f]
        tau, fb, e, lo, hi = detect(data["obs"][s], data["act"][s], data["obs"][f], data["act"][f], cal, dir_cols,
                                    disc_cols, cfg)
        rows.append((pid, rec.get("failure_mode"), tau, rec["command_fork"], fb))
    err = np.array([r[2] - r[3] for r in rows])
    out = {"all": summarize_errors(err)}
    for m in sorted({r[1] for r in rows}):
        out[m] = summarize_errors(np.array([r[2] - r[3] for r in rows if r[1] == m]))
    return cal, rows, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--set", nargs="*", default=[])
    ap.add_argument("--dir-cols", default="0,1,2,3,4,5")
    ap.add_argument("--misses", action="store_true")
    ap.add_argument("--space", default="state", choices=["state", "latent", "hybrid"])
    ap.add_argument("--trace", type=int, nargs="*", default=[], metavar="PAIR")
    ap.add_argument("--partners", default=None, metavar="COLS", help="e.g. 16,17,18 (the can position of Can)")
    args = ap.parse_args()
    settings = {}
    for kv in args.set:
        k, v = kv.split("=")
        settings[k] = float(v) if "." in v else int(v)
    dir_cols = tuple(int(c) for c in args.dir_cols.split(","))
    for root in args.roots:
        data = load(root, args.space)
        cal, rows, out = run(data, settings, dir_cols=dir_cols)
        print(root.name, cal.as_report())
        for m, d in out.items():
            print(f"  {m:10s} n={d['pairs']:3d} med={d['median_abs']:4.1f} w8={d['within_8']:.2f} "
                  f"late8={d['late_8']:.2f} worst_late={d['worst_late']:3d} worst_early={d['worst_early']:4d} "
                  f">20={d['beyond_20']}")
        if args.misses:
            for pid, mode, tau, truth, fb in rows:
                if abs(tau - truth) > 8:
                    print(f"    pair {pid} {mode} tau {tau} truth {truth} err {tau - truth} fallback {fb}")
        detected = {r[0]: r[2] for r in rows}
        for pid in args.trace:
            trace(data, cal, settings, pid, detected[pid], dir_cols)
        if args.partners:
            partners(data, cal, settings, [int(c) for c in args.partners.split(",")], dir_cols)


def trace(data, cal, settings, pid, tau, dir_cols, disc_cols=(6,)):
    from lerobot_fork.core.auto import AutoConfig, divergence, pair_components

    cfg = AutoConfig(**settings)
    (s, f), = [(s, f) for p, s, f in data["pairs"] if p == pid]
    comp, lo, hi = pair_components(cal.project(data["obs"][s]), data["act"][s], cal.project(data["obs"][f]),
                                   data["act"][f], cal.obs_scale,
                                   cal.act_scale, np.asarray(dir_cols), np.asarray(disc_cols), cfg.action_eps,
                                   cfg.tolerance, cfg.discrete_tolerance, cfg.start_frames)
    z = comp / np.where(cal.unit > 0, cal.unit, 1.0)
    e, s_run, acc = divergence(comp, cal.unit, cfg.smooth_width), np.zeros(len(z)), 0.0
    for i in range(len(e)):
        acc = max(0.0, acc + e[i] - 1.0)
        s_run[i] = acc
    rec = data["records"][f]
    print(f"  pair {pid} ({rec.get('failure_mode')}): detected {tau}, command fork {rec['command_fork']}, "
          f"height {cal.height:.2f}")
    for i in range(max(0, min(tau, rec["command_fork"]) - 3), min(len(e), max(tau, rec["command_fork"]) + 6)):
        print(f"    i {i:3d} e {e[i]:5.2f} S {s_run[i]:6.2f} | direction {z[i, 0]:4.2f} size {z[i, 1]:4.2f} "
              f"command {z[i, 2]:4.2f} state {z[i, 3]:4.2f} | success frames {lo[i]}-{hi[i]}")


def partners(data, cal, settings, cols, dir_cols):
    succ = sorted({s for _, s, _ in data["pairs"]})
    at1 = np.stack([data["obs"][s][min(1, len(data["obs"][s]) - 1), cols] for s in succ])
    frame0 = run(data, {**settings, "start_frames": 1}, dir_cols)[0]
    for name, c in (("start rule in use", cal), ("frame 0 alone", frame0)):
        p = c.extra["partners"]
        print(f"  null partners ({name}): mean distance in columns {cols} at frame 1 "
              f"{np.linalg.norm(at1 - at1[p], axis=1).mean():.4f}; CUSUM height {c.height:.2f}")


if __name__ == "__main__":
    main()
