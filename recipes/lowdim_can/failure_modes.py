"""What the sweep's failed rollouts did with the can: roll finished runs' final policies out again on the
sweep's own rollout seeds, with traces, and record each failure's kind in a results folder.

    python recipes/lowdim_can/failure_modes.py recipes/lowdim_can/results/2026-12-18_cpu_data_efficiency \
        --sweep outputs/sweep_data_eff_m2 --root outputs/ds/operator_mixed_s23 --train-pairs 20 --split-seeds 0

Writes RESULTS/failure_modes/runs/<run_id>.json (per rollout: outcome, kind, can measures; provenance) and .npz
(float16 traces of the can position and the gripper-to-can distance), one run at a time, skipping runs already
recorded (resumable), then rebuilds the folder (report.py): failure_modes.md, fig3_failure_kinds.png,
fig4_failure_traces.png. Each outcome is checked against the sweep's record of the same seed (success and the
final simulator state's digest); a difference stops with an error. Needs the runs' checkpoints (the live sweep
folder), about 3 s per rollout-core here.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.failure_modes import record_run
from lerobot_fork.experiments.lowdim_sweep import run_id
from lerobot_fork.experiments.results_folder import FAILURE_MODES, write_folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="the sweep's committed results folder (sweep_config.json, runs/)")
    ap.add_argument("--sweep", required=True, help="the live sweep folder with the runs' checkpoints")
    ap.add_argument("--root", required=True, help="the sweep's source dataset root (its env_args)")
    ap.add_argument("--train-pairs", type=int, nargs="+", required=True)
    ap.add_argument("--split-seeds", type=int, nargs="+", required=True)
    ap.add_argument("--methods", nargs="+", help="default: the sweep's methods")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    results = Path(args.results)
    methods = args.methods or json.loads((results / "sweep_config.json").read_text())["methods"]
    for n in args.train_pairs:
        for seed in args.split_seeds:
            for m in methods:
                record_run(args.sweep, args.root, run_id(n, seed, m), results / FAILURE_MODES, args.workers)
    print(f"{results}: {', '.join(write_folder(results))}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ForkError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
