"""Development only (issue 13, session 24; rendered seed 5, not the test seed 4): can auto align random_conv latents
once they are projected onto the directions that tell where a successful attempt is in its task? The projection
is learned on the successes alone (no label beyond success): Fisher's discriminant of time-normalized phase bins
(each success frame's t / (T - 1) in `bins` bins), so directions that move along the task and agree between
successes at the same phase come first, and directions that tell episodes apart (where the can stands) last.
Variants: auto on the projection alone, the alignment from the projection and the divergence from the full latents.

    .venv/bin/python scripts/dev/auto_latent_phase.py outputs/ds/scripted_img_s5 --dims 4 8 16 --bins 20

--table OUT writes, for each file given, the package's own auto on the state and on the latents, auto with
`phase_bins` 10-40 on the latents (20: the auto_latent preset), and auto with 0 and 20 phase bins in the hybrid
space (state and latent blocks), as docs/results/auto_latent_phase_dev.md:

    .venv/bin/python scripts/dev/auto_latent_phase.py outputs/ds/scripted_img_s5 outputs/ds/scripted_img_s10 \
        --table docs/results/auto_latent_phase_dev.md
(the rendered development files: seed 5 as scripts/dev/auto_latent_diag.py makes it, seed 10 the same way with
--seed 10; seed 4 is the test file)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import eigh

sys.path.insert(0, str(Path(__file__).parent))
import auto_dev
from auto_dev import load

from lerobot_fork.core import auto as A
from lerobot_fork.core.align import dtw_ranges
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

CONT, DISC = np.arange(6), np.array([6])


def phase_directions(episodes, bins, shrink, var_keep):
    """(mean [D], W [D, m_max]) Fisher directions of phase bins over the successes' frames, best first."""
    x = np.concatenate(episodes)
    phase = np.concatenate([np.minimum((np.arange(len(e)) / max(len(e) - 1, 1) * bins).astype(int), bins - 1)
                            for e in episodes])
    mean = x.mean(0)
    xc = x - mean
    _, s, vt = np.linalg.svd(xc, full_matrices=False)  # PCA first: D may exceed what the frames can estimate
    keep = int(np.searchsorted(np.cumsum(s ** 2) / np.sum(s ** 2), var_keep) + 1)
    p = vt[:keep].T  # [D, keep]
    z = xc @ p
    mu = np.stack([z[phase == b].mean(0) for b in range(bins)])
    counts = np.bincount(phase, minlength=bins)
    sb = (mu * counts[:, None]).T @ mu / len(z)
    r = z - mu[phase]
    sw = r.T @ r / len(z)
    sw = (1 - shrink) * sw + shrink * np.trace(sw) / keep * np.eye(keep)
    vals, vecs = eigh(sb, sw)
    order = np.argsort(vals)[::-1]
    return mean, p @ vecs[:, order], vals[order]


def auto(S, obs, cfg):
    """auto itself on observations obs [ep -> [T, D]] (auto_dev.run) -> (summary, CUSUM height)."""
    cal, _, out = auto_dev.run({**S, "obs": obs}, dataclasses.asdict(cfg))
    return out["all"], cal.height


def evaluate(S, align, cmp, cfg, weights=None):
    """auto with the DTW from `align` [ep -> [T, Da]] (its columns in auto's units there, times `weights` [Da])
    and the components from `cmp` [ep -> [T, Dc]]."""
    succ = sorted({s for _, s, _ in S["pairs"]})
    acts = S["act"]
    cal_a = A.calibrate([(align[s], acts[s]) for s in succ], CONT, DISC, cfg)
    w = 1.0 / cal_a.obs_scale if weights is None else weights / cal_a.obs_scale

    def ranges(f, s):
        return dtw_ranges(np.ascontiguousarray(align[f] * w), np.ascontiguousarray(align[s] * w))

    partner = cal_a.extra["partners"]
    obs = [np.ascontiguousarray(cmp[s], np.float64) for s in succ]
    act = [np.ascontiguousarray(acts[s], np.float64) for s in succ]
    spread_o = A.column_scales(np.concatenate(obs))
    diffs, rng = [], []
    for k in range(len(succ)):
        lo, hi = ranges(succ[k], succ[partner[k]])
        rng.append((lo, hi))
        diffs.append(A.column_differences(obs[partner[k]] / spread_o, obs[k] / spread_o, act[partner[k]], act[k], lo,
                                          hi, cfg.tolerance, cfg.start_frames))
    col = np.quantile(np.concatenate(diffs), cfg.quantile, axis=0)
    dim = obs[0].shape[1]
    col[:dim] *= spread_o
    obs_scale = np.where(col[:dim] > 0, col[:dim], spread_o)
    act_scale = np.where(col[dim:] > 0, col[dim:], A.column_scales(np.concatenate(act)))

    def comp(f_obs, f_act, s_obs, s_act, lo, hi):
        a_s, a_f = s_act.copy(), f_act.copy()
        a_s[:, CONT] /= act_scale[CONT]
        a_f[:, CONT] /= act_scale[CONT]
        return A.components(np.ascontiguousarray(s_obs / obs_scale), np.ascontiguousarray(f_obs / obs_scale), a_s,
                            a_f, lo, hi, CONT, DISC, cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance,
                            cfg.start_frames)

    comps = [comp(obs[k], act[k], obs[partner[k]], act[partner[k]], *rng[k]) for k in range(len(succ))]
    unit = np.maximum(np.quantile(np.concatenate(comps), cfg.quantile, axis=0), 1e-9)
    unit[2] = max(unit[2], 0.5)
    maxima = np.array([A.cusum_max(A.divergence(c, unit, 1)) for c in comps])
    height = max(float(np.quantile(maxima, 1 - cfg.false_alarm, method="higher")), 1.0)
    rejoin = max(1, round(cfg.rejoin * float(np.median([len(o) for o in obs]))))
    err = []
    for _, s, f in S["pairs"]:
        lo, hi = ranges(f, s)
        c = comp(np.ascontiguousarray(cmp[f], np.float64), acts[f], obs[succ.index(s)], acts[s], lo, hi)
        tau, _ = A.cusum_alarm(A.divergence(c, unit, 1), height, rejoin)
        err.append(tau - S["records"][f]["command_fork"])
    return summarize_errors(np.array(err)), height


def table(roots, out: Path):
    lines = ["# auto_latent on random_conv latents: development files only", "",
             ("Written by `scripts/dev/auto_latent_phase.py ... --table` (the package's auto, "
              "`AutoConfig(phase_bins=...)`). Against the command fork; within 8, late > 8 (share of failures), "
              "median |error|, worst early / late, CUSUM height."), "",
             "| file | space | phase_bins | within 8 | late > 8 | median | worst early | worst late | height |",
             "|---|---|---|---|---|---|---|---|---|"]
    for root in roots:
        for space, bins in (("state", 0), ("latent", 0), ("latent", 10), ("latent", 20), ("latent", 30), ("latent", 40),
                            ("hybrid", 0), ("hybrid", 20)):
            data = auto_dev.load(root, space)
            cal, _, res = auto_dev.run(data, {"phase_bins": bins})
            d = res["all"]
            mark = " (auto_latent)" if bins == 20 else ""
            lines.append(f"| {root.name} | {space} | {bins}{mark} | {d['within_8']:.2f} | {d['late_8']:.2f} | "
                         f"{d['median_abs']:.1f} | {d['worst_early']} | {d['worst_late']} | {cal.height:.2f} |")
            print(lines[-1], flush=True)
    out.write_text("\n".join(lines) + "\n")


def main():
    if "--table" in sys.argv:
        k = sys.argv.index("--table")
        return table([Path(r) for r in sys.argv[1:k]], Path(sys.argv[k + 1]))
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path)
    ap.add_argument("--dims", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--bins", type=int, nargs="+", default=[20])
    ap.add_argument("--shrink", type=float, nargs="+", default=[0.1])
    ap.add_argument("--var", type=float, default=0.99)
    ap.add_argument("--sklearn-only", action="store_true")
    ap.add_argument("--space", default="latent", choices=["state", "latent"])
    args = ap.parse_args()
    S = load(args.root, "state")
    X = S if args.space == "state" else load(args.root, "latent")
    cfg = A.AutoConfig()
    succ = sorted({s for _, s, _ in S["pairs"]})
    eps = sorted(X["obs"])
    full = {e: np.ascontiguousarray(X["obs"][e], np.float64) for e in eps}
    for name in ("as it is",):
        r, h = auto(S, full, cfg)
        print(f"{args.space} {name:40s} w8 {r['within_8']:.2f} late8 {r['late_8']:.2f} med {r['median_abs']:4.1f} "
              f"worst {r['worst_early']}/{r['worst_late']} height {h:.1f}", flush=True)
    r, h = evaluate(S, full, full, cfg)
    print(f"{args.space} {'two-space harness, one space':40s} w8 {r['within_8']:.2f} late8 {r['late_8']:.2f} "
          f"med {r['median_abs']:4.1f} worst {r['worst_early']}/{r['worst_late']} height {h:.1f}", flush=True)
    dl, da = full[eps[0]].shape[1], S["act"][eps[0]].shape[1]
    both = {e: np.hstack([full[e], S["act"][e]]) for e in eps}
    for share in (0.25, 0.5, 0.75):  # the actions' share of the DTW cost (per column: share / A, rest / D)
        wts = np.concatenate([np.full(dl, np.sqrt((1 - share) / dl)), np.full(da, np.sqrt(share / da))])
        r, h = evaluate(S, both, full, cfg, wts)
        print(f"{args.space} {'align latent+actions, share ' + str(share):40s} w8 {r['within_8']:.2f} "
              f"late8 {r['late_8']:.2f} med {r['median_abs']:4.1f} worst {r['worst_early']}/{r['worst_late']} "
              f"height {h:.1f}", flush=True)
    for bins in args.bins:
        proj = A.phase_projection([full[s] for s in succ], bins)  # the package's (scikit-learn LDA, Ledoit-Wolf)
        z = {e: np.ascontiguousarray(full[e] @ proj) for e in eps}
        r, h = auto(S, z, cfg)
        print(f"{args.space} {'sklearn LDA LW b' + str(bins) + ' alone':40s} w8 {r['within_8']:.2f} "
              f"late8 {r['late_8']:.2f} med {r['median_abs']:4.1f} worst {r['worst_early']}/{r['worst_late']} "
              f"height {h:.1f}", flush=True)
        for shrink in [] if args.sklearn_only else args.shrink:
            mean, w, _ = phase_directions([full[s] for s in succ], bins, shrink, args.var)
            for m in [d if d > 0 else bins - 1 for d in args.dims]:
                z = {e: np.ascontiguousarray((full[e] - mean) @ w[:, :m]) for e in eps}
                for name, al, cm in ((f"phase{m} b{bins} s{shrink} alone", z, z),
                                     (f"phase{m} b{bins} s{shrink} align, full cmp", z, full)):
                    r, h = auto(S, z, cfg) if cm is z else evaluate(S, al, cm, cfg)
                    print(f"{args.space} {name:40s} w8 {r['within_8']:.2f} late8 {r['late_8']:.2f} "
                          f"med {r['median_abs']:4.1f} worst {r['worst_early']}/{r['worst_late']} height {h:.1f}",
                          flush=True)


if __name__ == "__main__":
    main()
