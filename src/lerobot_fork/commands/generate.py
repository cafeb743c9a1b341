"""`lerobot-fork generate can-paired`: paired success/failure PickPlaceCan demos with the true fork recorded,
in the RoboMimic HDF5 layout. Calls `lerobot_fork.sim.generate.generate_can_paired`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lerobot_fork.sim.expert import FAILURE_MODES  # numpy only: --help stays fast
from lerobot_fork.sim.operator import OPERATOR_FAILURE_MODES

ALL_MODES = tuple(dict.fromkeys(FAILURE_MODES + OPERATOR_FAILURE_MODES))

NAME = "generate"
HELP = "Generate paired success/failure demonstrations with a known fork (simulation)."


def _modes(text: str) -> tuple[str, ...]:
    modes = tuple(m.strip() for m in text.split(",") if m.strip())
    unknown = [m for m in modes if m not in ALL_MODES]
    if not modes or unknown:
        raise argparse.ArgumentTypeError(f"scripted: {','.join(FAILURE_MODES)}; operator: "
                                         f"{','.join(OPERATOR_FAILURE_MODES)}; got {text!r}")
    return modes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="dataset", metavar="DATASET", required=True)
    can = sub.add_parser(
        "can-paired",
        help="robosuite PickPlaceCan pairs (one success, one failure per initial state), RoboMimic low-dim layout.",
        description="Scripted reactive expert in robosuite PickPlaceCan. Each pair starts both attempts from one "
        "initial state; the failure leaves the expert at a recorded step (the true fork). Written as a RoboMimic "
        "low-dim HDF5 with the ground truth in demo attributes (lerobot_fork_*).",
    )
    can.add_argument("--pairs", type=int, required=True, help="number of success/failure pairs")
    can.add_argument("--seed", type=int, required=True, help="seed; the same seed gives the same file contents")
    can.add_argument("--out", type=Path, required=True, help="output .hdf5 file (refused if it exists)")
    can.add_argument("--workers", type=int, default=None, help="simulation processes (default: every core)")
    can.add_argument(
        "--failure-modes",
        type=_modes,
        default=("toss",),
        help=f"comma-separated, drawn per pair (balanced); scripted: {','.join(FAILURE_MODES)}; operator: "
        f"{','.join(OPERATOR_FAILURE_MODES)} (default: toss)",
    )
    can.add_argument("--family", choices=["scripted", "operator"], default="scripted",
                     help="demonstrator: scripted (reactive proportional expert) or operator (a model of a person at a "
                          "SpaceMouse: sub-movements, drift, pauses, regrasps)")
    can.add_argument("--images", action="store_true", help="also render agentview and eye-in-hand 84x84 frames")
    can.add_argument("--valid-fraction", type=float, default=0.1, help="fraction of pairs in mask/valid")
    can.add_argument("--no-compression", action="store_true", help="write datasets without gzip")
    can.add_argument("--overwrite", action="store_true", help="replace an existing output")
    can.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from lerobot_fork.sim.generate import generate_can_paired

    stats = generate_can_paired(
        out=args.out,
        pairs=args.pairs,
        seed=args.seed,
        workers=args.workers,
        failure_modes=args.failure_modes,
        images=args.images,
        overwrite=args.overwrite,
        valid_fraction=args.valid_fraction,
        compression=None if args.no_compression else "gzip",
        progress=not args.quiet,
        family=args.family,
    )
    print(json.dumps(stats, indent=2))
    return 0
