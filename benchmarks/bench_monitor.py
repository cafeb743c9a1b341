"""Cost of the runtime fork monitor per control step (issue 15: <= 1 ms on one CPU core for a Can-sized library,
so it fits a 20 Hz loop), through the public streaming API (`Monitor.step`, Python overhead included).

Library: a planted task of Can size (D 23, A 7, references of 150-260 frames as the operator family's, 100 of
them as a 50-pair split's: 50 successes and 50 failure prefixes), or a saved library (--library, e.g. the one
`recipes/monitor_eval/run.py` writes under OUT/libraries/s0). Attempts of 400 steps (the Can horizon) are fed
step by step; the per-step time is the median over steps of the best of --repeats attempts, and the 99th
percentile is printed beside it. One numba thread.

    .venv/bin/python benchmarks/bench_monitor.py [--library DIR] [--neighbours 5]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from lerobot_fork.core.monitor import Monitor, MonitorConfig, build_library
from lerobot_fork.core.synthetic import planted_task

TARGET_MS = 1.0


def planted_library(neighbours: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    pairs = planted_task(rng, pairs=60, dim=23, adim=7, lengths=(150, 260), noise=0.01)
    refs = [(p[0], p[1]) for p in pairs[:50]] + [(p[2][:p[4]], p[3][:p[4]]) for p in pairs[:50]]
    lib = build_library(refs, [True] * 50 + [False] * 50, np.arange(6), np.array([6]),
                        MonitorConfig(neighbours=neighbours))
    attempts = [(np.concatenate([p[2], np.repeat(p[2][-1:], 400 - len(p[2]), 0)]),
                 np.concatenate([p[3], np.repeat(p[3][-1:], 400 - len(p[3]), 0)])) for p in pairs[50:]]
    return lib, attempts


def saved_library(path: str, neighbours: int):
    from dataclasses import replace

    from lerobot_fork.monitor.library_io import load_library

    lib = load_library(path)
    lib = replace(lib, config=replace(lib.config, neighbours=neighbours))
    rng = np.random.default_rng(0)
    attempts = []
    for k in rng.choice(len(lib.lengths), 10, replace=False):  # replays of references, padded to 400 steps
        n = int(lib.lengths[k])
        obs, act = lib.raw(k)
        obs = obs + 0.5 * lib.calibration.obs_scale * rng.normal(size=obs.shape)
        attempts.append((np.concatenate([obs, np.repeat(obs[-1:], 400 - n, 0)]),
                         np.concatenate([act, np.repeat(act[-1:], 400 - n, 0)])))
    return lib, attempts


def step_times(lib, obs, act) -> np.ndarray:
    monitor = Monitor(lib)
    monitor.reset(obs[0])
    out = np.empty(len(obs))
    for t in range(len(obs)):
        t0 = time.perf_counter()
        monitor.step(obs[t], act[t])
        out[t] = time.perf_counter() - t0
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", help="a saved monitor library (default: a planted Can-sized one)")
    ap.add_argument("--neighbours", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    lib, attempts = (saved_library(args.library, args.neighbours) if args.library
                     else planted_library(args.neighbours))
    step_times(lib, *attempts[0])  # compile
    per_attempt = []
    for obs, act in attempts:
        best = np.min([step_times(lib, obs, act) for _ in range(args.repeats)], axis=0)  # [T] best of repeats
        per_attempt.append(best)
    times = np.concatenate(per_attempt) * 1e3
    refs, frames, dim = lib.obs.shape
    print(f"library: {refs} references (longest {frames} frames), D {dim}, A {lib.act.shape[2]}, "
          f"{lib.config.neighbours} followed; {len(attempts)} attempts x {len(per_attempt[0])} steps, one thread")
    print(f"Monitor.step: median {np.median(times):.3f} ms, 99th percentile {np.percentile(times, 99):.3f} ms, "
          f"max {times.max():.3f} ms per step   (target <= {TARGET_MS:g} ms)")


if __name__ == "__main__":
    main()
