"""`lerobot-fork monitor-build`: a runtime-monitor library from a dataset and its truncation table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "monitor-build"
HELP = ("Build a runtime fork monitor library (lerobot_fork.monitor) from a dataset's safe frames (train successes, "
        "failures' pre-fork prefixes) and calibrate its alarm threshold on the held-out successes.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repo-id", required=True)
    p.add_argument("--root", type=Path, required=True, help="the source LeRobotDataset")
    p.add_argument("--table", type=Path, required=True,
                   help="its truncation table (curate's meta/lerobot_fork_truncation.parquet)")
    p.add_argument("--out", type=Path, required=True, help="library folder (refused if it exists)")
    p.add_argument("--neighbours", type=int, default=5, help="references followed per attempt")
    p.add_argument("--alpha", type=float, default=0.05, help="false-alarm rate of the threshold")
    p.add_argument("--step-cap", type=float, default=2.0,
                   help="cap on each step's divergence before the CUSUM (inf: uncapped)")
    p.add_argument("--phase-bins", type=int, default=20,
                   help="phase bins of the stall term (0: no stall term, the alarm on the CUSUM alone)")


def run(args) -> int:
    from lerobot_fork.core.monitor import MonitorConfig
    from lerobot_fork.monitor.library_io import library_from_dataset, save_library

    library, provenance = library_from_dataset(args.repo_id, args.root, args.table,
                                               MonitorConfig(neighbours=args.neighbours, alpha=args.alpha,
                                                             step_cap=args.step_cap, phase_bins=args.phase_bins))
    save_library(library, args.out, provenance)
    info = {k: v for k, v in library.threshold_info.items() if not k.endswith("calibration_maxima")}
    print(json.dumps({"references": len(library.lengths), "successes": int(library.is_success.sum()), **info}))
    return 0
