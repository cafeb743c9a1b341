"""The operator family's calibration runs (docs/results/operator_calibration/<iteration>/): BC-success closed-loop
success per iteration, from the committed run records, with each iteration's settings change (settings.diff).

    .venv/bin/python scripts/calibration_table.py > docs/results/operator_calibration/README.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scipy.stats import binomtest

FOLDER = Path(__file__).resolve().parents[1] / "docs" / "results" / "operator_calibration"


def main() -> int:
    print("# Operator family calibration: BC-success (BC-RNN-GMM, cpu-small budget) on 80 operator successes\n")
    print("Each row: one `recipes/lowdim_can/sweep.py --preset cpu-small --methods BC-success --split-seeds 0 "
          "--train-pairs 80 --curve-points 0` run on a 100-pair mixed-mode operator file; target band 0.6-0.85. "
          "Code: `sim/operator.py` of commit cead9be for iteration 1, then each iteration's `settings.diff` "
          "applied in order (the committed settings are iteration 4's).\n")
    print("| iteration | data seed | split seed | source sha256 | success | 95 % CI (Clopper-Pearson) | rollouts | "
          "settings changed from the previous iteration |")
    print("|---|---|---|---|---|---|---|---|")
    pooled: dict[str, list[int]] = {}
    for run in sorted(FOLDER.glob("iter*/n80_s*_BC-success.json")):
        r = json.loads(run.read_text())
        k, n = round(r["success"] * r["rollouts"]), r["rollouts"]
        counts = pooled.setdefault(run.parent.name.split("_")[0], [0, 0, 0])
        counts[0], counts[1], counts[2] = counts[0] + k, counts[1] + n, counts[2] + 1
        ci = binomtest(k, n).proportion_ci()
        diff = run.parent / "settings.diff"
        changed = [line[1:].strip() for line in diff.read_text().splitlines()
                   if line.startswith("+") and not line.startswith("+++")] if diff.is_file() else ["(first settings)"]
        seed = run.parent.name.split("_s")[-1]
        print(f"| {run.parent.name.split('_')[0]} | {seed} | {r['split_seed']} | {r['source_dataset_sha256'][:12]} | "
              f"{r['success']:.2f} | "
              f"{ci.low:.2f}-{ci.high:.2f} | {n} | {'<br>'.join(c.replace('|', '/') for c in changed)} |")
    print("\nPooled over the runs of each iteration:\n")
    print("| iteration | runs | successes / rollouts | success | 95 % CI (Clopper-Pearson) |")
    print("|---|---|---|---|---|")
    for name, (k, n, runs) in pooled.items():
        ci = binomtest(k, n).proportion_ci()
        print(f"| {name} | {runs} | {k} / {n} | {k / n:.2f} | {ci.low:.2f}-{ci.high:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
