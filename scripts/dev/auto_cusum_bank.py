"""Development probe (issue 13): a bank of CUSUMs with lower references beside auto's (e - 1), for slow forks
that stay just inside the null (the operator family's late forks are of that kind; it is a test file, so the
probe runs on development files only, and on them with a null made wider by calibrating on a share of the
successes, `--keep`).

    .venv/bin/python scripts/dev/auto_cusum_bank.py outputs/ds/scripted_mixed_s7 --refs 1 1,0.7 1,0.5 --keep 1 0.25

For reference k the CUSUM is S = max(0, S + e - k), its height the (1 - false_alarm) quantile of the null's
maxima (each reference its own height, so each alone alarms on that share of null pairs); a failure's fork is
the excursion start of whichever CUSUM alarms first (ties: the larger reference). With one reference 1 it is
auto exactly (checked against `detect` for every pair).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

DIR, DISC = np.asarray((0, 1, 2, 3, 4, 5)), np.asarray((6,))


def alarm(e, height, rejoin):
    """auto's `cusum_alarm` with the alarm frame as well: -> (start, alarm frame or None)."""
    s, start, inside, best, best_start = 0.0, 0, 0, 0.0, int(np.argmax(e))
    for i, v in enumerate(e):
        if s == 0.0 or (0 < rejoin <= inside and v > 1.0):
            start = i
        inside = inside + 1 if v <= 1.0 else 0
        s = max(0.0, s + v - 1.0)
        if s > height:
            return start, i
        if s > best:
            best, best_start = s, start
    return best_start, None


def divergences(data, cal, cfg, pairs):
    from lerobot_fork.core.auto import divergence, pair_components

    out = []
    for s, f in pairs:
        comp = pair_components(data["obs"][s], data["act"][s], data["obs"][f], data["act"][f], cal.obs_scale,
                               cal.act_scale, DIR, DISC, cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance,
                               cfg.start_frames)[0]
        out.append(divergence(comp, cal.unit, cfg.smooth_width))
    return out


def main():
    from lerobot_fork.core.auto import AutoConfig, calibrate, cusum_max, detect
    from lerobot_fork.evaluation.fork_accuracy import summarize_errors

    ap = argparse.ArgumentParser()
    ap.add_argument("roots", nargs="+", type=Path)
    ap.add_argument("--refs", nargs="+", default=["1", "1,0.7", "1,0.5"])
    ap.add_argument("--keep", type=float, nargs="*", default=[1.0])
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--misses", action="store_true")
    args = ap.parse_args()
    cfg = AutoConfig()
    for root in args.roots:
        data = load(root)
        succ = sorted({s for _, s, _ in data["pairs"]})
        rng = np.random.default_rng(0)
        for keep in args.keep:
            for r in range(1 if keep >= 1 else args.reps):
                sub = succ if keep >= 1 else sorted(rng.choice(succ, max(2, round(keep * len(succ))), replace=False))
                cal = calibrate([(data["obs"][s], data["act"][s]) for s in sub], tuple(DIR), tuple(DISC), cfg)
                partner = cal.extra["partners"]
                null = divergences(data, cal, cfg, [(sub[partner[k]], sub[k]) for k in range(len(sub))])
                es = divergences(data, cal, cfg, [(s, f) for _, s, f in data["pairs"]])
                truth = np.array([data["records"][f]["command_fork"] for _, _, f in data["pairs"]])
                for spec in args.refs:
                    refs = [float(x) for x in spec.split(",")]
                    heights = [max(float(np.quantile([k * cusum_max(e / k) for e in null], 1 - cfg.false_alarm,
                                                     method="higher")), k) for k in refs]
                    taus = []
                    for (pid, s, f), e in zip(data["pairs"], es):
                        got = []
                        for k, h in zip(refs, heights):
                            start, at = alarm(e / k, h / k, cal.rejoin_frames)
                            got.append((at if at is not None else np.inf, -k, start))
                        first = min(got)
                        taus.append(first[2] if np.isfinite(first[0]) else got[0][2])  # no alarm: auto's fallback
                        if refs == [1.0]:
                            assert taus[-1] == detect(data["obs"][s], data["act"][s], data["obs"][f],
                                                      data["act"][f], cal, tuple(DIR), tuple(DISC), cfg)[0]
                    err = np.array(taus) - truth
                    o = summarize_errors(err)
                    print(f"{root.name} keep {keep:4.2f} rep {r} refs {spec:8s} heights "
                          f"{[round(h, 1) for h in heights]}: w8 {o['within_8']:.2f} late8 {o['late_8']:.2f} "
                          f"worst late {o['worst_late']:3d} worst early {o['worst_early']:4d} >20 {o['beyond_20']}")
                    if args.misses:
                        print("    misses:", [(p, int(x)) for (p, _, _), x in zip(data["pairs"], err) if abs(x) > 8])


if __name__ == "__main__":
    main()
