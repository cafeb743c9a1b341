"""What the curves of the default detector show where it misses (issue 13's report: "where a mode misses, say
what the curves show"). For each failure whose fork is off by more than 8 steps, from auto's own divergence e
and CUSUM S on that pair (the calibration of the whole file, as evaluate-forks runs it):

- early: whether S reached the height before the command fork (the failure left the successes' range before the
  plan switched: its largest state component there, in null units, says by how much) or only started the
  excursion that the fork later carried over the height (a plateau of e near 1 that never went back to 0);
- late: for how many frames after the command fork e stayed at or under 1 (inside the null), its mean there, and
  whether the excursion that alarmed restarted after a return (the rejoin rule).

    .venv/bin/python scripts/fork_miss_curves.py outputs/ds/scripted_mixed_s2 [--space latent] > docs/results/...

Running it on a test file is a look at that file; the report says how often each was looked at.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent / "dev"))
from auto_dev import load  # the mining arrays of a converted dataset, cached beside it

DIR, DISC = (0, 1, 2, 3, 4, 5), (6,)


def cusum(e):
    s, out = 0.0, np.zeros(len(e))
    for i, v in enumerate(e):
        s = max(0.0, s + v - 1.0)
        out[i] = s
    return out


def describe(e, st, tau, truth, height, rejoin):
    from lerobot_fork.core.auto import cusum_alarm

    s = cusum(e)
    err = tau - truth
    start = int(cusum_alarm(e, height, rejoin)[0])  # the excursion's start before the flank dated it back
    flank = f" (its excursion starts at {start}; the rising flank dates it {start - tau} earlier)" if start != tau else ""
    if err < 0:
        before = s[:truth]
        reached = bool(np.any(before > height))
        first_over = int(np.argmax(before > height)) if reached else None
        kind = (f"S over the height at {first_over} ({first_over - truth:+d}), before the command fork: the failure "
                f"left the null first (largest state component before the fork {st[:truth].max():.1f} units, "
                f"largest e {e[:truth].max():.1f})") if reached else \
            (f"excursion from {start} carried over the height by the fork: S between {tau} and the fork "
             f"{s[tau:truth].min():.2f}-{s[tau:truth].max():.2f}, e there median {np.median(e[tau:truth]):.2f}")
        return kind + flank
    inside = 0
    for v in e[truth:tau]:
        if v > 1.0:
            break
        inside += 1
    frac = float(np.mean(e[truth:tau] <= 1.0)) if tau > truth else 0.0
    seg = s[truth:tau]
    rose = bool(np.any(seg > 0))
    back = rose and bool(np.any(seg[int(np.argmax(seg > 0)):] == 0.0))  # else the rejoin rule restarted it
    how = ("; S stayed at 0 until the detection" if not rose else
           f"; S rose after the fork (to {s[truth:tau].max():.2f}) and fell back to 0 before the alarming excursion"
           if back else f"; S rose after the fork (to {s[truth:tau].max():.2f}) and the alarming excursion restarted "
           f"after a return of {rejoin} frames inside the null (the rejoin rule)")
    return (f"e <= 1 for the first {inside} frames after the command fork, {frac:.0%} of the frames up to the "
            f"detection (mean e {np.mean(e[truth:tau]):.2f}, largest {e[truth:tau].max():.2f})" + how + flank)


def main():
    from lerobot_fork.core.auto import AutoConfig, calibrate, detect
    from lerobot_fork.core.config import default_preset, get_preset

    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path)
    ap.add_argument("--space", default="state", choices=["state", "latent", "hybrid"])
    ap.add_argument("--look", default="", help="what the header says of this look at the file")
    args = ap.parse_args()
    name = default_preset(args.space)
    cfg = get_preset(name)
    assert isinstance(cfg, AutoConfig)
    data = load(args.root, args.space)
    succ = sorted({s for _, s, _ in data["pairs"]})
    cal = calibrate([(data["obs"][s], data["act"][s]) for s in succ], DIR, DISC, cfg)
    print(f"# `scripts/fork_miss_curves.py {args.root}{' --space ' + args.space if args.space != 'state' else ''}`"
          f"{' (' + args.look + ')' if args.look else ''}")
    print(f"# {args.root.name}, {args.space} space, preset {name}: height {cal.height:.2f}, rejoin "
          f"{cal.rejoin_frames} frames, units {({k: round(v, 3) for k, v in cal.as_report()['units'].items()})}")
    n = late = early = 0
    for pid, s, f in data["pairs"]:
        rec = data["records"][f]
        tau, fb, e, _, _, st = detect(data["obs"][s], data["act"][s], data["obs"][f], data["act"][f], cal, DIR,
                                        DISC, cfg, with_state=True)
        truth = int(rec["command_fork"])
        n += 1
        if abs(tau - truth) <= 8:
            continue
        late, early = late + (tau > truth), early + (tau < truth)
        print(f"pair {pid:3d} {rec.get('failure_mode'):9s} {tau - truth:+4d} (detected {tau}, command fork {truth}, "
              f"length {len(e)}{', fallback' if fb else ''}): {describe(e, st, tau, truth, cal.height, cal.rejoin_frames)}")
    print(f"# {n} pairs, {early} early and {late} late by more than 8")


if __name__ == "__main__":
    main()
