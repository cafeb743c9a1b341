"""Cost per episode of folding per-episode stats: lerobot's `aggregate_stats([acc, s])` against
`fast_stats.StatsFold` (bit-identical), side by side in one run, on a Can-sized low-dim episode layout
(23-D state, 7-D action, lerobot's default features, a bool flag; 120 frames).

    .venv/bin/python benchmarks/bench_stats_fold.py --episodes 2000 > benchmarks/results/bench_stats_fold.txt
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from lerobot.datasets.compute_stats import aggregate_stats

from lerobot_fork.datasets.fast_stats import StatsFold, numeric_episode_stats


def episode_stats(rng, frames: int) -> dict:
    return numeric_episode_stats({
        "observation.state": rng.normal(size=(frames, 23)).astype(np.float32),
        "action": rng.normal(size=(frames, 7)).astype(np.float32),
        "timestamp": (np.arange(frames) / 20).astype(np.float32), "frame_index": np.arange(frames),
        "episode_index": np.zeros(frames, np.int64), "index": np.arange(frames),
        "task_index": np.zeros(frames, np.int64), "next.success": np.zeros(frames, bool)})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    stream = [episode_stats(rng, 120) for _ in range(args.episodes)]
    best = {"aggregate_stats": np.inf, "StatsFold": np.inf}
    for _ in range(args.repeats):
        t = time.perf_counter()
        acc = None
        for s in stream:
            acc = s if acc is None else aggregate_stats([acc, s])
        best["aggregate_stats"] = min(best["aggregate_stats"], time.perf_counter() - t)
        t = time.perf_counter()
        fold = StatsFold()
        for s in stream:
            fold.add(s)
        result = fold.result()
        best["StatsFold"] = min(best["StatsFold"], time.perf_counter() - t)
    same = all(result[k][n].tobytes() == acc[k][n].tobytes() for k in acc for n in acc[k])
    for name, seconds in best.items():
        print(f"{name}: {1e3 * seconds / args.episodes:.3f} ms per episode (best of {args.repeats})")
    print(f"ratio: {best['aggregate_stats'] / best['StatsFold']:.1f}x; results bit-identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
