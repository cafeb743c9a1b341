"""Merging sweeps run on the same splits (recipes/lowdim_can/compare.py): a CoP-prefix-only sweep with another
fork preset is paired with the main sweep's runs by split seed and train-pair count. Sweeps are merged only
when their source dataset hashes and their settings other than FREE agree."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.lowdim_sweep import read_runs, runs_frame

FREE = {"methods", "preset", "align", "out", "notes", "curve_points", "curve_methods", "parallel_runs",
        "workers", "threads"}  # settings that may differ between merged sweeps


def load_sweep(spec: str) -> tuple[pd.DataFrame, dict]:
    """spec: a sweep folder, or DIR=NAME to rename its single method NAME.
    -> its runs and {"config": settings other than FREE, "hashes": source dataset sha256s, "folder"}."""
    folder, _, name = spec.partition("=")
    config = json.loads((Path(folder) / "sweep_config.json").read_text())
    records = read_runs(Path(folder))
    if not records:
        raise ForkError(f"no finished runs in {folder}", file=folder)
    runs = runs_frame(records)
    if name:
        if runs.method.nunique() != 1:
            raise ForkError(f"{folder}: DIR=NAME renames a single-method sweep, found {sorted(runs.method.unique())}",
                            file=folder)
        runs["method"] = name
    hashes = {r["source_dataset_sha256"] for r in records}
    return runs, {"config": {k: v for k, v in config.items() if k not in FREE}, "hashes": hashes, "folder": folder}


def merge_sweeps(specs: list[str], moved_data: bool = False) -> pd.DataFrame:
    """The runs of every sweep in specs, refused unless they are paired with the first one's (moved_data: a
    different dataset folder `root` is accepted when the source hashes agree)."""
    loaded = [load_sweep(s) for s in specs]
    ref = loaded[0][1]
    for _, info in loaded[1:]:
        diff = {k for k in set(ref["config"]) | set(info["config"]) if ref["config"].get(k) != info["config"].get(k)}
        if moved_data:
            diff.discard("root")
        if diff or info["hashes"] != ref["hashes"]:
            raise ForkError(f"{info['folder']} does not match {ref['folder']} (settings {sorted(diff)} or the "
                            "source dataset differ): its runs are not paired with the others", file=info["folder"])
    return pd.concat([r for r, _ in loaded], ignore_index=True)


def comparisons(specs: list[str], runs: pd.DataFrame, compare=None) -> list[tuple[str, str]]:
    """compare: METHOD:BASELINE strings; without them, the first renamed method against every other."""
    if compare:
        return [tuple(c.split(":", 1)) for c in compare]
    named = [s.partition("=")[2] for s in specs if "=" in s]
    if not named:
        raise ForkError("give --compare METHOD:BASELINE or name a sweep DIR=NAME")
    return [(named[0], m) for m in sorted(runs.method.unique()) if m != named[0]]
