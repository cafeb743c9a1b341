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
moved or renamed between the sweeps. Run records are read in both layouts (`runs/<id>/result.json` of a live
sweep, `runs/<id>.json` of a committed results folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_fork.experiments.figures import plot_success_per_method
from lerobot_fork.experiments.lowdim_sweep import RUN_COLUMNS
from lerobot_fork.experiments.merge import comparisons, merge_sweeps
from lerobot_fork.experiments.stats import paired_comparisons, results_markdown, results_table


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweeps", nargs="+", help="sweep folders, optionally DIR=NAME")
    ap.add_argument("--out", required=True)
    ap.add_argument("--compare", nargs="+", default=None,
                    help="comparisons METHOD:BASELINE (default: the first renamed method against every other)")
    ap.add_argument("--moved-data", action="store_true",
                    help="accept a different dataset folder (root) when the source dataset hashes agree")
    args = ap.parse_args(argv)
    runs = merge_sweeps(args.sweeps, args.moved_data)
    comps = comparisons(args.sweeps, runs, args.compare)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = results_markdown(results_table(runs), paired_comparisons(runs, comps))
    runs[RUN_COLUMNS].to_csv(out / "runs.csv", index=False)
    (out / "results.md").write_text(text)
    plot_success_per_method(runs, out / "fig1_success_per_method.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
