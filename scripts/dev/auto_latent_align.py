"""Where auto loses on random_conv latents (issue 13, development only: the rendered seed 5, not the test seed 4):
the DTW alignment taken from one observation space and the divergence from another. Spaces: state (the 23 Can
columns), latent (random_conv, 2 cameras), proprio (the robot's 9 columns, what an image dataset also has) and
proprio+latent. The alignment space's own auto calibration scales its columns; the comparison space's units come
from the null aligned that way.

    .venv/bin/python scripts/dev/auto_latent_align.py outputs/ds/scripted_img_s5   # made as auto_latent_diag.py says
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

from lerobot_fork.core import auto as A
from lerobot_fork.core.align import dtw_ranges
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

CONT, DISC = np.arange(6), np.array([6])
root = Path(sys.argv[1])
S = load(root, "state")
L = load(root, "latent")
cfg = A.AutoConfig()
PROPRIO = np.arange(9)


def arrays(kind, ep):
    if kind == "state":
        return S["obs"][ep]
    if kind == "latent":
        return L["obs"][ep]
    if kind == "proprio":
        return S["obs"][ep][:, PROPRIO]
    if kind == "proprio+latent":
        return np.hstack([S["obs"][ep][:, PROPRIO], L["obs"][ep]])
    raise KeyError(kind)


def run(align_kind, cmp_kind):
    succ = sorted({s for _, s, _ in S["pairs"]})
    acts = {e: S["act"][e] for e in S["act"]}
    # alignment space: auto's own calibration there gives its column scales
    cal_a = A.calibrate([(arrays(align_kind, s), acts[s]) for s in succ], CONT, DISC, cfg)

    def ranges(f, s):
        return dtw_ranges(
            np.ascontiguousarray(arrays(align_kind, f) / cal_a.obs_scale),
            np.ascontiguousarray(arrays(align_kind, s) / cal_a.obs_scale),
        )

    # comparison space: column units from the null aligned in the alignment space
    partner = cal_a.extra["partners"]
    obs = [np.ascontiguousarray(arrays(cmp_kind, s), np.float64) for s in succ]
    act = [np.ascontiguousarray(acts[s], np.float64) for s in succ]
    spread_o = A.column_scales(np.concatenate(obs))
    diffs, rng = [], []
    for k in range(len(succ)):
        lo, hi = ranges(succ[k], succ[partner[k]])
        rng.append((lo, hi))
        diffs.append(
            A.column_differences(
                obs[partner[k]] / spread_o,
                obs[k] / spread_o,
                act[partner[k]],
                act[k],
                lo,
                hi,
                cfg.tolerance,
                cfg.start_frames,
            )
        )
    col = np.quantile(np.concatenate(diffs), cfg.quantile, axis=0)
    dim = obs[0].shape[1]
    col[:dim] *= spread_o
    obs_scale = np.where(col[:dim] > 0, col[:dim], spread_o)
    spread_a = A.column_scales(np.concatenate(act))
    act_scale = np.where(col[dim:] > 0, col[dim:], spread_a)

    def comp(f_obs, f_act, s_obs, s_act, lo, hi):
        a_s, a_f = s_act.copy(), f_act.copy()
        a_s[:, CONT] /= act_scale[CONT]
        a_f[:, CONT] /= act_scale[CONT]
        return A.components(
            np.ascontiguousarray(s_obs / obs_scale),
            np.ascontiguousarray(f_obs / obs_scale),
            a_s,
            a_f,
            lo,
            hi,
            CONT,
            DISC,
            cfg.action_eps,
            cfg.tolerance,
            cfg.discrete_tolerance,
            cfg.start_frames,
        )

    comps = [comp(obs[k], act[k], obs[partner[k]], act[partner[k]], *rng[k]) for k in range(len(succ))]
    unit = np.maximum(np.quantile(np.concatenate(comps), cfg.quantile, axis=0), 1e-9)
    unit[2] = max(unit[2], 0.5)
    maxima = np.array([A.cusum_max(A.divergence(c, unit, 1)) for c in comps])
    height = max(float(np.quantile(maxima, 1 - cfg.false_alarm, method="higher")), 1.0)
    err = []
    for _, s, f in S["pairs"]:
        lo, hi = ranges(f, s)
        c = comp(arrays(cmp_kind, f), acts[f], arrays(cmp_kind, s), acts[s], lo, hi)
        tau, _ = A.cusum_alarm(A.divergence(c, unit, 1), height)
        err.append(tau - S["records"][f]["command_fork"])
    r = summarize_errors(np.array(err))
    print(
        f"align {align_kind:15s} compare {cmp_kind:15s}: within 8 {r['within_8']:.2f} late>8 {r['late_8']:.2f} median {r['median_abs']:.1f} height {height:.1f}",
        flush=True,
    )


for a, c in [
    ("state", "state"),
    ("latent", "latent"),
    ("proprio", "proprio"),
    ("proprio", "latent"),
    ("proprio", "proprio+latent"),
    ("state", "latent"),
    ("proprio+latent", "proprio+latent"),
]:
    run(a, c)
