"""Development harness (issue 13, session 21): ways to date an auto alarm other than the start of its CUSUM
excursion, on development files only. Each pair's alarm (excursion start a0, alarm frame b; same calibration and
divergence as `auto`) is re-dated by one rule:

- none: a0 (auto before the rejoin rule);
- mle_end / mle_win: the maximum-likelihood change in mean after a0 (argmax over a of (sum_{a..n} (e - mu0))^2 /
  (n - a + 1), mu0 the null's mean e; n the failure's last frame, or b + (b - a0));
- drift / driftW: the start of the last excursion before b of a CUSUM with drift (mu0 + mu1) / 2, mu1 the mean e
  over the alarm frame and the next W frames (W = b - a0 without a number): the change point for that post-change
  mean;
- gapN / gapfX: the first frame leaving the null after the last run of at least N frames (X of the median success
  length) inside it (e <= 1) in [a0, b]: the rule `auto` adopted (AutoConfig.rejoin).

    .venv/bin/python scripts/dev/auto_redate.py none,mle_win,drift,gap6,gapf0.05 outputs/ds/scripted_mixed_s7
    .venv/bin/python scripts/dev/auto_redate.py gapf0.05,gapf0.05+flank0.75 outputs/ds/scripted_mixed_s9 --keep 0.25 3
    .venv/bin/python scripts/dev/auto_redate.py gapf0.05,gapf0.05+flank0.75 FILE ... --table   # summed over files
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from auto_dev import load

from lerobot_fork.core.auto import AutoConfig, calibrate, cusum_alarm, divergence, pair_components
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

DIR, DISC = np.arange(6), np.array([6])


def excursion(e, h):
    """(a0, b) of the first CUSUM excursion over h, None without an alarm."""
    s, start = 0.0, 0
    for i in range(len(e)):
        if s == 0.0:
            start = i
        s = max(0.0, s + e[i] - 1.0)
        if s > h:
            return start, i
    return None


def redate(e, a0, b, mu0, mode, median_length):
    n = len(e) - 1
    if mode in ("mle_end", "mle_win"):
        if mode == "mle_win":
            n = min(n, b + (b - a0))
        best, arg = -1.0, a0
        for a in range(a0, b + 1):
            s = float(np.sum(e[a:n + 1] - mu0))
            g = s * s / (n - a + 1) if s > 0 else 0.0
            if g > best:
                best, arg = g, a
        return arg
    if mode.startswith("drift"):
        w = int(mode[5:]) if len(mode) > 5 else b - a0
        k = max(1.0, (mu0 + e[b:min(n, b + max(w, 1)) + 1].mean()) / 2)
        s, start = 0.0, a0
        for i in range(a0, b + 1):
            if s == 0.0:
                start = i
            s = max(0.0, s + e[i] - k)
        return start if s > 0 else b
    if "+" in mode:  # a rule, then another from the frame it returned
        first, second = mode.split("+", 1)
        return redate(e, redate(e, a0, b, mu0, first, median_length), b, mu0, second, median_length)
    if mode.startswith("flank"):  # mu0 here: the null's e values, sorted
        q, i = float(np.quantile(mu0, float(mode[5:]))), a0
        while i > 0 and e[i - 1] > q:
            i -= 1
        return i
    if mode.startswith("hover"):  # hoverX: restart where e leaves again after S stayed <= X for the rejoin frames
        x, g = float(mode[5:]), max(1, round(0.05 * median_length))
        s, run, start = 0.0, 0, a0
        for i in range(a0, b + 1):
            if run >= g and e[i] > 1.0:
                start = i
            s = max(0.0, s + e[i] - 1.0)
            run = run + 1 if s <= x else 0
        return start
    if mode.startswith("floor"):
        x, s, start = float(mode[5:]), 0.0, a0
        for i in range(a0, b + 1):
            if s <= x:
                start = i
            s = max(0.0, s + e[i] - 1.0)
        return start
    if mode.startswith("gap"):
        g = max(1, round(float(mode[4:]) * median_length)) if mode.startswith("gapf") else int(mode[3:])
        run, start = 0, a0
        for i in range(a0, b + 1):
            if e[i] <= 1.0:
                run += 1
            else:
                if run >= g:
                    start = i
                run = 0
        return start
    return a0


def main(modes, root, keep=1.0, rep=0, space="state"):
    cfg = AutoConfig(rejoin=0.0, phase_bins=20 if space != "state" else 0)  # auto, or auto_latent off state
    d = load(Path(root), space)
    succ = sorted({s for _, s, _ in d["pairs"]})
    if keep < 1.0:  # a wider null: calibrated on a random share of the successes (every failure still against its own)
        succ = sorted(np.random.default_rng(rep).choice(succ, max(2, round(keep * len(succ))), replace=False))
    cal = calibrate([(d["obs"][s], d["act"][s]) for s in succ], DIR, DISC, cfg)
    d = {**d, "obs": {k: cal.project(np.ascontiguousarray(v, np.float64)) for k, v in d["obs"].items()}}
    S = [(d["obs"][s], d["act"][s]) for s in succ]
    args = (cal.obs_scale, cal.act_scale, DIR, DISC, cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance,
            cfg.start_frames)
    part = cal.extra["partners"]
    null_e = np.sort(np.concatenate([divergence(pair_components(S[part[k]][0], S[part[k]][1], S[k][0], S[k][1],
                                                                *args)[0], cal.unit, 1) for k in range(len(S))]))
    mu0 = null_e.mean()
    median_length = float(np.median([len(o) for o, _ in S]))
    es = []
    for pid, s, f in d["pairs"]:
        rec = d["records"][f]
        comp = pair_components(d["obs"][s], d["act"][s], d["obs"][f], d["act"][f], *args)[0]
        es.append((pid, rec.get("failure_mode"), rec["command_fork"], divergence(comp, cal.unit, 1)))
    summaries = {}
    for mode in modes:
        errs, miss = [], []
        for pid, m, truth, e in es:
            r = excursion(e, cal.height)
            if r is None:  # no alarm: the fallback (a trailing "!" flanks it too: gapf0.05+flank0.75!)
                t = cusum_alarm(e, cal.height)[0]
                if mode.endswith("!"):
                    t = redate(e, t, t, null_e, mode.rstrip("!").split("+")[-1], median_length)
            else:
                t = redate(e, r[0], r[1], null_e if "flank" in mode else mu0, mode.rstrip("!"), median_length)
            errs.append(t - truth)
            if abs(t - truth) > 8:
                miss.append(f"{pid} {m} {t - truth:+d}")
        sm = summarize_errors(np.array(errs))
        summaries[mode] = (sm, np.array(errs))
        tag = ("" if space == "state" else " " + space) + (f" keep {keep} rep {rep}" if keep < 1 else "")
        print(f"{Path(root).name}{tag} {mode}: within 8 {sm['within_8']:.2f}, late > 8 {sm['late_8']:.2f}, late > 4 "
              f"{sm['late_4']:.2f}, worst late {sm['worst_late']}, worst early {sm['worst_early']}, median abs "
              f"{sm['median_abs']:.1f}; beyond 8: {', '.join(miss) or 'none'}")
    return summaries


def table(modes, roots, space="state"):
    """Markdown: per mode, within 8 summed over the files and the forks late by more than 8 / 4, worst late / early
    over all of them (the session-25 flank table of docs/fork_accuracy.md)."""
    errs = {m: [] for m in modes}
    for root in roots:
        for m, (_, e) in main(modes, root, space=space).items():
            errs[m].append(e)
    out = ["| dating | within 8, summed over the files | forks late > 8 | forks late > 4 | worst late | worst early |",
           "|---|---|---|---|---|---|"]
    for m in modes:
        w8 = sum(float(np.mean(np.abs(e) <= 8)) for e in errs[m])
        a = np.concatenate(errs[m])
        out.append(f"| {m} | {w8:.2f} | {int(np.sum(a > 8))} | {int(np.sum(a > 4))} | {int(a.max()):+d} | "
                   f"{int(a.min()):+d} |")
    return "\n".join(out)


if __name__ == "__main__":
    argv, keep, reps, space = sys.argv[1:], 1.0, 1, "state"
    as_table = "--table" in argv  # one markdown table over the files (after each file's lines)
    argv = [a for a in argv if a != "--table"]
    if "--space" in argv:  # --space latent|hybrid: auto_latent's projection first (phase_bins=20)
        k = argv.index("--space")
        space = argv[k + 1]
        argv = argv[:k] + argv[k + 2:]
    if "--keep" in argv:  # --keep SHARE REPS
        k = argv.index("--keep")
        keep, reps = float(argv[k + 1]), int(argv[k + 2])
        argv = argv[:k] + argv[k + 3:]
    if as_table:
        print(table(argv[0].split(","), argv[1:], space))
        sys.exit()
    for root in argv[1:]:
        for rep in range(reps):
            main(argv[0].split(","), root, keep, rep, space)
