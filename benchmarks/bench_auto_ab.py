"""The auto detector of this tree against another revision's, rounds interleaved, so that the shared machine's
load changes hit both alike (absolute pairs/s on these hosts vary by 1.5x between runs of unchanged code; the
ratio is what a speed change is judged by).

Each side is a worker process importing lerobot_fork from its own source tree (the baseline's whole package:
its DTW and its detector); the parent asks them in turn to mine the same planted Can-sized task (bench_core.py's
pairs, calibrated on its first 50 pairs by each side) and checks that both give the same forks. E.g.

    git worktree add /tmp/base cb00c14
    .venv/bin/python benchmarks/bench_auto_ab.py --baseline-src /tmp/base/src

(--forks-may-differ for a change that moves forks on purpose.) Prints each side's median pairs/s and the median, min and max of the per-round time ratio.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE_SRC = Path(__file__).resolve().parents[1] / "src"


def worker(pairs: int) -> None:
    """Mine the task once per line read from stdin; print the seconds it took (the first line: a fork digest)."""
    import time

    from lerobot_fork.core.detectors import mine_auto
    from lerobot_fork.core.synthetic import planted_task

    task = [p[:4] for p in planted_task(np.random.default_rng(1), pairs=pairs, dim=23, adim=7,
                                        lengths=(100, 150), noise=0.01)]
    cal = mine_auto(task[:50]).calibration
    forks = mine_auto(task, calibration=cal)
    digest = hashlib.sha256(np.asarray(forks.tau_f).tobytes() + np.asarray(forks.fallback).tobytes()).hexdigest()
    print(digest, flush=True)
    for _ in sys.stdin:
        t = time.perf_counter()
        mine_auto(task, calibration=cal)
        print(time.perf_counter() - t, flush=True)


def spawn(src: Path, pairs: int) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, __file__, "--worker", "--pairs", str(pairs)], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline-src", type=Path, help="the `src` folder of the other revision")
    ap.add_argument("--pairs", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--forks-may-differ", action="store_true",
                    help="time a change that moves forks on purpose (says so and goes on)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args.pairs)
    if args.baseline_src is None:
        ap.error("--baseline-src is required")
    same = True
    sides = {"baseline": spawn(args.baseline_src.resolve(), args.pairs), "this tree": spawn(HERE_SRC, args.pairs)}
    digests = {name: p.stdout.readline().strip() for name, p in sides.items()}
    if len(set(digests.values())) != 1:
        if not args.forks_may_differ:
            raise SystemExit(f"the two revisions give different forks on the benchmark task: {digests}")
        print("the two revisions give different forks on the benchmark task (--forks-may-differ)")
        same = False
    times = {name: [] for name in sides}
    for _ in range(args.rounds):
        for name, p in sides.items():  # one side at a time: the other waits on its stdin
            p.stdin.write("run\n")
            p.stdin.flush()
            times[name].append(float(p.stdout.readline()))
    for p in sides.values():
        p.stdin.close()
        p.wait()
    t_base, t_ours = np.array(times["baseline"]), np.array(times["this tree"])
    ratio = t_base / t_ours
    print(f"pairs: {args.pairs} (T 100-150, D 23, A 7), one thread each, {args.rounds} interleaved rounds, "
          + ("same forks" if same else "forks differ"))
    print(f"baseline ({args.baseline_src}): {args.pairs / np.median(t_base):8.0f} pairs/s (median)")
    print(f"this tree ({HERE_SRC}): {args.pairs / np.median(t_ours):8.0f} pairs/s (median)")
    print(f"speed-up this / baseline: median {np.median(ratio):.2f}x (min {ratio.min():.2f}, max {ratio.max():.2f})")


if __name__ == "__main__":
    main()
