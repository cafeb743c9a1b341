"""Development only (issue 13, session 24; rendered seeds 5 and 10): auto_latent's projection plus one column, the
norm of each frame's residual off the successes' principal subspace (standardized latents, PCA to `var` of the
variance): what successes never do, for the within-phase forks (a miss aimed beside the can) the projection drops.

    .venv/bin/python scripts/dev/auto_latent_residual.py outputs/ds/scripted_img_s5 outputs/ds/scripted_img_s10
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

from lerobot_fork.core import auto as A
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

CONT, DISC = np.arange(6), np.array([6])
for root in map(Path, sys.argv[1:]):
    S, L = load(root, "state"), load(root, "latent")
    succ = sorted({s for _, s, _ in S["pairs"]})
    P = A.phase_projection([L["obs"][s] for s in succ], 20)
    X = np.concatenate([L["obs"][s] for s in succ])
    mu, sd = X.mean(0), X.std(0) + 1e-9
    _, sv, vt = np.linalg.svd((X - mu) / sd, full_matrices=False)
    for var in (0.9, 0.95, 0.99):
        V = vt[: int(np.searchsorted(np.cumsum(sv**2) / np.sum(sv**2), var) + 1)].T

        def features(o, V=V, P=P, mu=mu, sd=sd):
            z = (o - mu) / sd
            return np.hstack([o @ P, np.linalg.norm(z - (z @ V) @ V.T, axis=1, keepdims=True)])

        obs = {e: np.ascontiguousarray(features(o)) for e, o in L["obs"].items()}
        cfg = A.AutoConfig()
        cal = A.calibrate([(obs[s], S["act"][s]) for s in succ], CONT, DISC, cfg)
        rows = [(S["records"][f]["failure_mode"],
                 A.detect(obs[s], S["act"][s], obs[f], S["act"][f], cal, CONT, DISC, cfg)[0]
                 - S["records"][f]["command_fork"]) for _, s, f in S["pairs"]]
        d = summarize_errors(np.array([e for _, e in rows]))
        miss = summarize_errors(np.array([e for m, e in rows if m == "miss"]))
        print(f"{root.name} var {var} k {V.shape[1]}: within 8 {d['within_8']:.2f} late > 8 {d['late_8']:.2f} "
              f"median {d['median_abs']} worst {d['worst_early']} / {d['worst_late']}; miss within 8 "
              f"{miss['within_8']:.2f}", flush=True)
