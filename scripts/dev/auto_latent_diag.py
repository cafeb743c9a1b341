"""Why auto is weak on random_conv latents (issue 13), on the rendered development file (seed 5, 40 pairs; seed 4
is the test file): auto as it is, without its observation component, with only it, and on PCA-reduced latents.
Writes docs/results/auto_latent_dev.md.

    lerobot-fork generate can-paired --pairs 40 --seed 5 --failure-modes toss,drop,wrong_bin,miss --images \
        --out outputs/gen/scripted_img_s5.hdf5 --workers 2
    lerobot-fork convert robomimic --hdf5 outputs/gen/scripted_img_s5.hdf5 --repo-id local/scripted_img_s5 \
        --root outputs/ds/scripted_img_s5
    .venv/bin/python scripts/dev/auto_latent_diag.py outputs/ds/scripted_img_s5
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from auto_dev import load

from lerobot_fork.core import auto as A
from lerobot_fork.evaluation.fork_accuracy import summarize_errors

CONT, DISC = np.arange(6), np.array([6])


def score(d, obs, cal, cfg):
    err = [A.detect(obs[s], d["act"][s], obs[f], d["act"][f], cal, CONT, DISC, cfg)[0] - d["records"][f]["command_fork"]
           for _, s, f in d["pairs"]]
    r = summarize_errors(np.array(err))
    return f"{r['within_8']:.2f} | {r['late_8']:.2f} | {r['median_abs']:.1f} | {cal.height:.2f}"


def main():
    root = Path(sys.argv[1])
    cfg = A.AutoConfig()
    lines = ["# auto on random_conv latents: development diagnosis (scripts/dev/auto_latent_diag.py)", "",
             f"File {root.name} (rendered development pairs; not the test file). Columns: within 8, late > 8, median "
             "|error|, CUSUM height.", "", "| variant | within 8 | late > 8 | median | height |", "|---|---|---|---|---|"]
    for space in ("state", "latent"):
        d = load(root, space)
        succ = sorted({s for _, s, _ in d["pairs"]})
        cal = A.calibrate([(d["obs"][s], d["act"][s]) for s in succ], CONT, DISC, cfg)
        lines.append(f"| {space}, auto as it is | {score(d, d['obs'], cal, cfg)} |")
        if space == "state":
            continue
        obs, act = [d["obs"][s] for s in succ], [d["act"][s] for s in succ]
        part = cal.extra["partners"]
        comps = [A.pair_components(obs[part[k]], act[part[k]], obs[k], act[k], cal.obs_scale, cal.act_scale, CONT,
                                   DISC, cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance, cfg.start_frames)[0]
                 for k in range(len(obs))]
        for drop, name in (([3], "without the observation component"), ([0, 1, 2], "observation component only")):
            u = cal.unit.copy()
            u[drop] = 0
            maxima = np.array([A.cusum_max(A.divergence(c, u, 1)) for c in comps])
            h = max(float(np.quantile(maxima, 1 - cfg.false_alarm, method="higher")), 1.0)
            lines.append(f"| latent, {name} | {score(d, d['obs'], dataclasses.replace(cal, unit=u, height=h), cfg)} |")
        x = np.concatenate(obs)
        mu, sd = x.mean(0), x.std(0) + 1e-12
        _, sv, vt = np.linalg.svd((x - mu) / sd, full_matrices=False)
        explained = np.cumsum(sv ** 2) / np.sum(sv ** 2)
        for frac in (0.8, 0.95, 0.99):
            k = int(np.searchsorted(explained, frac) + 1)
            reduced = {e: ((o - mu) / sd) @ vt[:k].T for e, o in d["obs"].items()}
            cal_r = A.calibrate([(reduced[s], d["act"][s]) for s in succ], CONT, DISC, cfg)
            lines.append(f"| latent, PCA to {k} components ({frac:.0%} of the variance) | {score(d, reduced, cal_r, cfg)} |")
    target = Path(__file__).resolve().parents[2] / "docs" / "results" / "auto_latent_dev.md"
    target.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
