"""README "Measured here" rows of the cpu-data-efficiency sweep on the committed dataset, one per train-pair
count, generated from the folder's results.csv (itself generated from the run records by
recipes/lowdim_can/report.py). Prints the rows; --write replaces them in README.md (rows starting with PREFIX),
in train-pair order, where the first of them stood.

    python scripts/readme_sweep_rows.py [--write] [FOLDER]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FOLDER = "recipes/lowdim_can/results/2026-12-18_cpu_data_efficiency"
PREFIX = "| closed loop, cpu-data-efficiency on the committed dataset"
NAMES = {"CoP-prefix": "CoP-prefix (auto)", "Midpoint-prefix": "Midpoint"}
ORDER = ["BC-all", "BC-success", "CoP-prefix", "CoP-prefix-paper", "Midpoint-prefix", "CoP+16"]


def rows(folder: str) -> list[str]:
    table = pd.read_csv(ROOT / folder / "results.csv")
    seeds = 5  # the preset's split seeds per train-pair count (sweep_config.json)
    out = []
    for pairs, group in sorted(table.groupby("train_pairs"), key=lambda g: -g[0]):
        group = group.set_index("method")
        cells = ", ".join(f"{NAMES.get(m, m)} {group.loc[m, 'mean']:.3f} ({int(group.loc[m, 'runs'])} runs)"
                          for m in ORDER if m in group.index)
        done = int(group["runs"].min())
        out.append(f"{PREFIX} (`recipes/lowdim_can/data/`), {pairs} train pairs, "
                   f"{'' if done == seeds else f'up to {int(group.runs.max())} of '}{seeds} split seeds"
                   f"{'' if done == seeds else ' so far'} (`{folder}/README.md`) | {cells}; mean of runs x 50 "
                   "rollouts; a different file from the 2026-12-15 20-pair row, not paired with it |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", nargs="?", default=FOLDER)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    new = rows(args.folder)
    if not args.write:
        print("\n".join(new))
        return 0
    readme = ROOT / "README.md"
    lines = readme.read_text().split("\n")
    at = [k for k, line in enumerate(lines) if line.startswith(PREFIX)]
    if not at:
        raise SystemExit(f"no row starting with {PREFIX!r} in {readme}")
    lines = lines[:at[0]] + new + [line for k, line in enumerate(lines[at[0]:], at[0]) if k not in at]
    readme.write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
