"""Per demonstrator family and failure mode: generation speed, redraws and length distributions of generated
paired Can files (read from the files themselves: their generator attributes and demo lengths).

    .venv/bin/python scripts/family_stats.py outputs/gen/operator_mixed_s23.hdf5 outputs/gen/scripted_mixed_s2.hdf5 \
        outputs/gen/operator_speed20.hdf5 outputs/gen/scripted_speed20.hdf5 \
        > docs/results/families.md
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

from lerobot_fork.sim.robomimic_file import GENERATOR_ATTR, TIMING_ATTR, read_ground_truth


def family_rows(path: Path) -> tuple[dict, list[dict]]:
    with h5py.File(path, "r") as f:
        generator = json.loads(f["data"].attrs[GENERATOR_ATTR])
        # wall-clock figures: in the file (made before session 5) or in the generate command's record beside it
        beside = path.with_suffix(".json")
        timing = json.loads(f["data"].attrs[TIMING_ATTR]) if TIMING_ATTR in f["data"].attrs else \
            json.loads(beside.read_text())
        lengths = {name: int(f["data"][name].attrs["num_samples"]) for name in f["data"]}
    truth = read_ground_truth(path)
    groups: dict[str, list[int]] = {"success": []}
    forks: dict[str, list[float]] = {}
    for t in truth:
        key = "success" if t["role"] == "success" else t["failure_mode"]
        groups.setdefault(key, []).append(lengths[t["name"]])
        if t["role"] == "failure" and t["command_fork"] is not None and t["command_fork"] >= 0:
            forks.setdefault(key, []).append(t["command_fork"] / lengths[t["name"]])
    rows = []
    for key, values in groups.items():
        v = np.asarray(values)
        redraws = generator["redraws"]["success"] if key == "success" else generator["failure_redraws_by_mode"][key]
        rows.append({"demos": key, "n": len(v), "median": float(np.median(v)), "p10": float(np.percentile(v, 10)),
                     "p90": float(np.percentile(v, 90)), "min": int(v.min()), "max": int(v.max()), "redraws": redraws,
                     "fork_time": float(np.median(forks[key])) if key in forks else None})
    return {**generator, **timing, "file": path.name}, rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    print("| file | family | pairs | seed | workers | pairs/min | redraws (success / failure / initial state) |")
    print("|---|---|---|---|---|---|---|")
    tables = []
    for path in args.files:
        head, rows = family_rows(path)
        r = head["redraws"]
        print(f"| {head['file']} | {head.get('family', 'scripted')} | {head['pairs']} | {head['seed']} | "
              f"{head['workers']} | {head['pairs_per_minute']:.2f} | {r['success']} / {r['failure']} / "
              f"{r['initial_state']} |")
        tables.append((head, rows))
    for head, rows in tables:
        print(f"\n{head.get('family', 'scripted')} family ({head['file']}): demo lengths in steps, redraws, median "
              "command fork as a fraction of the failure\n")
        print("| demos | n | median | p10 | p90 | min | max | redraws | fork time |")
        print("|---|---|---|---|---|---|---|---|---|")
        for row in rows:
            ft = "" if row["fork_time"] is None else f"{row['fork_time']:.2f}"
            print(f"| {row['demos']} | {row['n']} | {row['median']:.0f} | {row['p10']:.0f} | {row['p90']:.0f} | "
                  f"{row['min']} | {row['max']} | {row['redraws']} | {ft} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
