"""Merge finished sweeps into one results table, paired comparisons and Fig. 1, e.g. the main cpu-small sweep
and a CoP-prefix-only sweep on the same splits with another fork preset:

    python recipes/lowdim_can/sweep.py --preset cpu-small --root outputs/can100 --out outputs/sweep_action_onset \
        --methods CoP-prefix --fork-preset action_onset_can --align dtw
    python recipes/lowdim_can/compare.py --out outputs/sweep_compare \
        outputs/sweep_cpu_small_9k outputs/sweep_action_onset=CoP-prefix[action_onset_can]

A sweep given as DIR=NAME has its single method renamed NAME. Runs are matched by split seed and train-pair
count, so only sweeps with the same data, splits and training settings should be merged (checked: the
source dataset hash and the sweep settings other than methods, fork preset and alignment must agree).
--moved-data accepts a different dataset folder (`root`) when the source hashes agree: a dataset that was
moved or renamed between the sweeps.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.figures import plot_success_per_method
from lerobot_fork.experiments.lowdim_sweep import collect_runs
from lerobot_fork.experiments.stats import paired_comparisons, results_table, to_markdown

FREE = {"methods", "preset", "align", "out", "notes", "curve_points", "curve_methods", "parallel_runs",
        "workers", "threads"}  # settings that may differ between merged sweeps


def load(spec: str) -> tuple[pd.DataFrame, dict]:
    folder, _, name = spec.partition("=")
    config = json.loads((Path(folder) / "sweep_config.json").read_text())
    runs = collect_runs(Path(folder))
    if runs.empty:
        raise ForkError(f"no finished runs in {folder}", file=folder)
    if name:
        if runs.method.nunique() != 1:
            raise ForkError(f"{folder}: DIR=NAME renames a single-method sweep, found {sorted(runs.method.unique())}",
                            file=folder)
        runs["method"] = name
    hashes = set()
    for p in (Path(folder) / "runs").glob("*/result.json"):
        hashes.add(json.loads(p.read_text())["source_dataset_sha256"])
    return runs, {"config": {k: v for k, v in config.items() if k not in FREE}, "hashes": hashes, "folder": folder}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweeps", nargs="+", help="sweep folders, optionally DIR=NAME")
    ap.add_argument("--out", required=True)
    ap.add_argument("--compare", nargs="+", default=None,
                    help="comparisons METHOD:BASELINE (default: the first renamed method against every other)")
    ap.add_argument("--moved-data", action="store_true",
                    help="accept a different dataset folder (root) when the source dataset hashes agree")
    args = ap.parse_args(argv)
    loaded = [load(s) for s in args.sweeps]
    ref = loaded[0][1]
    for _, info in loaded[1:]:
        diff = {k for k in set(ref["config"]) | set(info["config"]) if ref["config"].get(k) != info["config"].get(k)}
        if args.moved_data:
            diff.discard("root")
        if diff or info["hashes"] != ref["hashes"]:
            raise ForkError(f"{info['folder']} does not match {ref['folder']} (settings {sorted(diff)} or the "
                            "source dataset differ): its runs are not paired with the others", file=info["folder"])
    runs = pd.concat([r for r, _ in loaded], ignore_index=True)
    if args.compare:
        comps = [tuple(c.split(":", 1)) for c in args.compare]
    else:
        named = [s.partition("=")[2] for s in args.sweeps if "=" in s]
        if not named:
            raise ForkError("give --compare METHOD:BASELINE or name a sweep DIR=NAME")
        comps = [(named[0], m) for m in sorted(runs.method.unique()) if m != named[0]]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table, paired = results_table(runs), paired_comparisons(runs, comps)
    runs.to_csv(out / "runs.csv", index=False)
    text = ("# Closed-loop success per method\n\n" + to_markdown(table) +
            "\n# Paired comparisons (two-sided paired t-test on seed-level success)\n\n" + to_markdown(paired))
    (out / "results.md").write_text(text)
    plot_success_per_method(runs, out / "fig1_success_per_method.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
