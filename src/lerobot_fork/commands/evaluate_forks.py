"""`lerobot-fork evaluate-forks`: mined vs true fork on a dataset that carries ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_fork.core.config import DEFAULT_LATENT_PRESET, DEFAULT_PRESET, PRESETS, default_preset

NAME = "evaluate-forks"
HELP = "Error of the mined failure fork against the recorded true fork, per failure mode, preset and alignment."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repo-id", required=True)
    p.add_argument("--root", type=Path, required=True, help="local LeRobotDataset with true forks in its sidecar")
    p.add_argument("--presets", nargs="+", default=None, choices=sorted(PRESETS),
                   help=f"detector presets (default {DEFAULT_PRESET}, {DEFAULT_LATENT_PRESET} with --space latent or hybrid); "
                        "auto always aligns by DTW")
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

    if args.presets is None:
        args.presets = [default_preset(args.space)]
    result = evaluate_forks(args.repo_id, args.root, tuple(args.presets), tuple(args.align), space=args.space,
                            encoder=args.encoder, encoder_weights=args.encoder_weights, cameras=args.cameras,
                            device=args.device, quaternion_continuity=not args.no_quaternion_continuity,
                            truth=args.truth)
    out = write_fork_accuracy(result, args.out)
    write_record(out / "record.json", args, result.calibrations)
    print((out / "summary.md").read_text())
    print(f"tables and plot: {out}")
    return 0


def write_record(path: Path, args, calibrations: dict) -> None:
    """What made the tables: the command, the code revision, every preset's config and hash, what the
    self-calibrating detectors learned on this dataset, the dataset's source file (sha256) and the generator
    settings stored in it (when the file is at hand)."""
    import json
    import os
    import sys

    from lerobot_fork.core.config import get_preset
    from lerobot_fork.datasets.sidecar import read_sidecar
    from lerobot_fork.provenance import code_revision, environment

    source = read_sidecar(args.root)["source"]
    record = {"command": ["lerobot-fork", *sys.argv[1:]], "code_revision": code_revision(), "environment": environment(),
              "dataset": {"repo_id": args.repo_id, "source_file": source.get("file"),
                          "source_sha256": source.get("sha256"), "adapter": source.get("adapter"),
                          "generator": _generator_settings(source.get("file"))},
              "truth": args.truth, "space": args.space, "aligns": args.align,
              "quaternion_continuity": not args.no_quaternion_continuity,
              "presets": {name: {"config": get_preset(name).to_dict(), "hash": get_preset(name).hash()}
                          for name in args.presets},
              "calibrations": calibrations}
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(record, indent=1, default=str) + "\n")
    os.replace(partial, path)


def _generator_settings(file) -> dict | None:
    import json

    import h5py

    from lerobot_fork.sim.robomimic_file import GENERATOR_ATTR, REVISION_ATTR

    try:
        with h5py.File(file, "r") as f:
            attrs = f["data"].attrs
            out = json.loads(attrs[GENERATOR_ATTR]) if GENERATOR_ATTR in attrs else None
            if out is not None and REVISION_ATTR in attrs:
                out["code_revision"] = json.loads(attrs[REVISION_ATTR])
            return out
    except (OSError, KeyError, TypeError, ValueError):
        return None  # the source file is not at hand (or not ours): its sha256 above still names it
