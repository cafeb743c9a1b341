"""How far `flank` (session 25) moved auto's forks on development files: per file the forks that moved, by how
many frames, and the errors of the moved ones before and after (`flank=0` is auto before it).

    .venv/bin/python scripts/dev/auto_flank_moves.py outputs/ds/scripted_mixed_s0 ... [--space latent]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load, run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--space", default="state", choices=["state", "latent", "hybrid"])
    ap.add_argument("--flank", type=float, nargs="*", default=[0.75])
    args = ap.parse_args()
    base = {"phase_bins": 20} if args.space != "state" else {}
    for root in args.roots:
        data = load(root, args.space)
        _, before, out0 = run(data, {**base, "flank": 0.0})
        for fl in args.flank:
            _, after, out1 = run(data, {**base, "flank": fl})
            moves = [(b[0], b[2] - b[3], a[2] - a[3]) for b, a in zip(before, after) if a[2] != b[2]]
            by = Counter(a - b for _, b, a in moves)
            print(f"{root.name} {args.space} flank {fl}: {len(moves)} of {len(before)} forks moved "
                  f"({', '.join(f'{k:+d}: {v}' for k, v in sorted(by.items()))}); within 8 "
                  f"{out0['all']['within_8']:.2f} -> {out1['all']['within_8']:.2f}, late > 8 "
                  f"{out0['all']['late_8']:.2f} -> {out1['all']['late_8']:.2f}, late > 4 "
                  f"{out0['all']['late_4']:.2f} -> {out1['all']['late_4']:.2f}; errors of the moved ones: "
                  + ", ".join(f"{p}: {b:+d} -> {a:+d}" for p, b, a in moves if abs(b) > 8 or abs(a) > 8 or
                              np.sign(a) != np.sign(b))
                  + (" (others within 8 both ways)" if moves else ""))


if __name__ == "__main__":
    main()
