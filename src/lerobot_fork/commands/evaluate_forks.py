"""`lerobot-fork evaluate-forks`: mined vs true fork on a dataset that carries ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_fork.core.config import DEFAULT_PRESET, PRESETS

NAME = "evaluate-forks"
HELP = "Error of the mined failure fork against the recorded true fork, per failure mode, preset and alignment."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repo-id", required=True)
    p.add_argument("--root", type=Path, required=True, help="local LeRobotDataset with true forks in its sidecar")
    p.add_argument("--presets", nargs="+", default=[DEFAULT_PRESET], choices=sorted(PRESETS),
                   help=f"detector presets (default {DEFAULT_PRESET}); auto always aligns by DTW")
    p.add_argument("--align", nargs="+", default=["time", "dtw"], choices=["time", "dtw"])
    p.add_argument("--space", choices=["state", "latent", "hybrid"], default="state")
    p.add_argument("--encoder", default=None)
    p.add_argument("--encoder-weights", default=None)
    p.add_argument("--cameras", nargs="+", default=None)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-quaternion-continuity", action="store_true", help="mine on the raw quaternion columns")
    p.add_argument("--truth", choices=["command_fork", "true_fork"], default="command_fork",
                   help="command_fork: where the failure's commands leave the expert's (default); true_fork: where "
                        "the failure behaviour takes over (docs/fork_accuracy.md)")
    p.add_argument("--out", type=Path, required=True, help="folder for the tables and the plot")


def run(args) -> int:
    from lerobot_fork.evaluation.fork_accuracy import evaluate_forks, write_fork_accuracy

    result = evaluate_forks(args.repo_id, args.root, tuple(args.presets), tuple(args.align), space=args.space,
                            encoder=args.encoder, encoder_weights=args.encoder_weights, cameras=args.cameras,
                            device=args.device, quaternion_continuity=not args.no_quaternion_continuity,
                            truth=args.truth)
    out = write_fork_accuracy(result, args.out)
    print((out / "summary.md").read_text())
    print(f"tables and plot: {out}")
    return 0
