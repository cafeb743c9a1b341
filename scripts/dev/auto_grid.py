"""The development grid behind the auto detector's defaults (issue 13): within-8 share, late > 8 share and worst
errors on the two development files for quantile x false-alarm share, then smoothing, tolerance, damping and
command tolerance around the chosen point. Writes docs/results/auto_dev_grid.md, with each file's calibration
(component units, CUSUM height) at the defaults.

    .venv/bin/python scripts/dev/auto_grid.py outputs/ds/scripted_mixed_s0 outputs/ds/scripted_toss_s1
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load, run

GRID = [{"quantile": q, "false_alarm": fa} for q in (0.85, 0.9, 0.925, 0.95, 0.99) for fa in (0.05, 0.1, 0.2, 0.3)]
AROUND = [{"smooth_width": 3}, {"smooth_width": 5}, {"tolerance": 2}, {"action_eps": 0.1}, {"action_eps": 0.5},
          {"discrete_tolerance": 1}, {"discrete_tolerance": 5}]


def main():
    roots = [Path(r) for r in sys.argv[1:]]
    data = {r.name: load(r) for r in roots}
    out = ["# auto detector: development grid (scripts/dev/auto_grid.py)", "",
           "Development files only. Defaults: quantile 0.925, false_alarm 0.2, smooth_width 1, tolerance 1, "
           "action_eps 0.25, discrete_tolerance 3.", "",
           "| settings | " + " | ".join(f"{n} within 8 / late>8 / worst late / worst early" for n in data) + " |",
           "|---|" + "---|" * len(data)]
    for settings in GRID + AROUND:
        cells = []
        for name, d in data.items():
            _, _, res = run(d, settings)
            a = res["all"]
            cells.append(f"{a['within_8']:.2f} / {a['late_8']:.2f} / {a['worst_late']} / {a['worst_early']}")
        out.append("| " + ", ".join(f"{k} {v}" for k, v in settings.items()) + " | " + " | ".join(cells) + " |")
    out += ["", "Calibration at the defaults:", ""]
    for name, d in data.items():
        cal, _, _ = run(d, {})
        out.append(f"- {name}: {cal.as_report()}")
    target = Path(__file__).resolve().parents[2] / "docs" / "results" / "auto_dev_grid.md"
    target.write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
