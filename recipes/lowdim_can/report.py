"""Rebuild a results folder from its run records: every table and CSV (results.md / .csv, paired.csv,
runs.csv, learning_curve.csv, or the merged comparison named in compare.json), every figure, and the
generated section of its README.md.

    python recipes/lowdim_can/report.py recipes/lowdim_can/results/2026-12-15_cpu_small_9k
    python recipes/lowdim_can/report.py --check recipes/lowdim_can/results/*/

--check rewrites nothing: it exits 1 and prints `file:line: committed ..., regenerated ...` for every table,
CSV or README section that differs from the one the run records give. It compares the text artefacts only;
figures (PNG) are regenerated without --check and never compared.
"""

from __future__ import annotations

import argparse
import sys

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.results_folder import check_folder, write_folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", help="results folders (sweep_config.json and runs/)")
    ap.add_argument("--check", action="store_true",
                    help="compare the committed tables, CSVs and README sections with the regenerated ones "
                         "(text only, figures are not compared); exit 1 on a difference")
    args = ap.parse_args(argv)
    if args.check:
        problems = [line for folder in args.folders for line in check_folder(folder)]
        print("\n".join(problems) if problems else f"{len(args.folders)} folder(s) match their run records")
        return 1 if problems else 0
    for folder in args.folders:
        print(f"{folder}: {', '.join(write_folder(folder))}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ForkError as e:  # bad input: one line, exit 2 (as lerobot-fork does)
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
