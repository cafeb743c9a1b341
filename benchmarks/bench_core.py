"""Throughput of the batch fork miner on synthetic Can-sized pairs (T 100-150, D 23, A 7), one core.

Prints pairs/s for time and DTW alignment, and, on the same pairs in the same run, tslearn's dtw_path
(Sakoe-Chiba, same radius) as a ratio against our DTW (alignment plus the whole miner).
Targets (issue 2): >= 20,000 pairs/s with time alignment; DTW with its path no slower than tslearn's dtw_path.
The auto detector (issue 13, the default): >= 5,000 pairs/s on one core, on pairs of one task (`planted_task`,
its null needs successes that do the same thing), calibration on the pairs' successes timed apart.

    .venv/bin/python benchmarks/bench_core.py --pairs 5000
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from lerobot_fork.core import MinerConfig, mine_packed, mine_pairs
from lerobot_fork.core.detectors import mine_auto
from lerobot_fork.core.synthetic import planted_pair, planted_task


def make_pairs(n, seed=0):
    rng = np.random.default_rng(seed)
    pairs = []
    for _ in range(n):
        ts = int(rng.integers(100, 151))
        tf = int(rng.integers(100, 151))
        pairs.append(planted_pair(rng, ts, int(ts * rng.uniform(0.3, 0.7)), tf, dim=23, adim=7, noise=0.01)[:4])
    return pairs


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=5000)
    ap.add_argument("--tslearn-pairs", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    pairs = make_pairs(args.pairs)
    for align in ("time", "dtw"):  # compile
        mine_pairs(pairs[:2], MinerConfig(align=align))
    t_time = best_of(lambda: mine_pairs(pairs, MinerConfig(align="time")), args.repeats)
    t_dtw = best_of(lambda: mine_pairs(pairs, MinerConfig(align="dtw")), args.repeats)
    packed = [np.concatenate([p[r] for p in pairs]) for r in range(4)]
    ts, tf = [len(p[0]) for p in pairs], [len(p[2]) for p in pairs]
    t_packed = best_of(lambda: mine_packed(*packed, ts, tf, MinerConfig(align="time")), args.repeats)
    print(f"pairs: {args.pairs} (T 100-150, D 23, A 7), one thread")
    print(f"time alignment, packed arrays (mine_packed): {args.pairs / t_packed:10.0f} pairs/s   (target >= 20,000)")
    print(f"time alignment, list of pairs (mine_pairs):  {args.pairs / t_time:10.0f} pairs/s   (packs, then the same)")
    print(f"dtw alignment,  list of pairs (mine_pairs):  {args.pairs / t_dtw:10.0f} pairs/s   (whole miner, radius 25)")
    task = [p[:4] for p in planted_task(np.random.default_rng(1), pairs=args.pairs, dim=23, adim=7,
                                        lengths=(100, 150), noise=0.01)]
    cal = mine_auto(task[:50]).calibration  # compile
    t_cal = best_of(lambda: mine_auto(task[:200], calibration=None), 1)
    t_auto = best_of(lambda: mine_auto(task, calibration=cal), args.repeats)
    print(f"auto detector, list of pairs (mine_auto):   {args.pairs / t_auto:10.0f} pairs/s   (target >= 5,000; "
          f"calibrated once; calibrating on 200 successes + mining 200 pairs: {t_cal:.2f} s)")
    try:
        from tslearn.metrics import dtw_path
    except ImportError:
        print("tslearn not installed: skipping the comparison (pip install -e '.[dev]')")
        return
    sub = pairs[: args.tslearn_pairs]
    dtw_path(sub[0][0], sub[0][2], global_constraint="sakoe_chiba", sakoe_chiba_radius=25)
    t_ts = best_of(lambda: [dtw_path(p[0], p[2], global_constraint="sakoe_chiba", sakoe_chiba_radius=25)
                            for p in sub], args.repeats)
    t_ours = best_of(lambda: mine_pairs(sub, MinerConfig(align="dtw")), args.repeats)
    print(f"tslearn dtw_path: {len(sub) / t_ts:9.0f} pairs/s (path only)   ours (path + miner): "
          f"{len(sub) / t_ours:.0f} pairs/s   ratio ours/tslearn = {t_ts / t_ours:.2f}x")


if __name__ == "__main__":
    main()
