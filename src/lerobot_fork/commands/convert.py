"""`lerobot-fork convert robomimic`: a RoboMimic HDF5 file -> LeRobotDataset v3.0 + sidecar."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

NAME = "convert"
HELP = "Convert a source dataset into a LeRobotDataset v3.0 with the lerobot-fork sidecar."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sources = parser.add_subparsers(dest="source", metavar="SOURCE", required=True)
    p = sources.add_parser(
        "robomimic",
        help="a RoboMimic HDF5 file (Can Paired and same-layout families)",
        description="Convert a RoboMimic HDF5 file; each demo becomes one episode.",
    )
    p.add_argument("--hdf5", type=Path, required=True, help="input RoboMimic HDF5 file (only read)")
    p.add_argument("--repo-id", required=True, help="dataset repo id, e.g. local/can_paired")
    p.add_argument(
        "--root", type=Path, required=True, help="output folder (must not exist unless --overwrite)"
    )
    p.add_argument(
        "--adapter",
        default="robomimic_can_paired",
        help="adapter family name (see adapters/) or path to a JSON spec (default: robomimic_can_paired)",
    )
    p.add_argument(
        "--state-keys",
        nargs="+",
        metavar="KEY",
        help="obs keys concatenated into observation.state (default: the adapter's)",
    )
    p.add_argument(
        "--cameras",
        nargs="*",
        metavar="KEY",
        help="obs image keys stored as observation.images.*; default: the adapter's cameras the file has; "
        "give the flag with no keys for none",
    )
    p.add_argument(
        "--min-length", type=int, default=20, help="refuse demos shorter than this (H + Delta; default 20)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output dataset")


def run(args: argparse.Namespace) -> int:
    # lerobot logs a long torchcodec traceback at import when FFmpeg's shared libraries are missing;
    # this command writes image features only (no video decoding), so keep it quiet.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = convert_robomimic(
        args.hdf5,
        args.repo_id,
        args.root,
        adapter=args.adapter,
        state_keys=args.state_keys,
        cameras=args.cameras,
        min_length=args.min_length,
        overwrite=args.overwrite,
    )
    print(f"wrote {root}")
    return 0
