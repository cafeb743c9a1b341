"""Development (issue 13, session 24): how often auto_latent (default) or auto (`auto`) dates a planted fork late by
more than 2 on 60 random embedded planted tasks (`core.synthetic.embedded_task`, the tests' embedding: 6-16 pairs,
32-512 latent columns, per-episode constants 0-3x the path, per-frame noise 0-0.5). Session 24's figures (9 and 13
of 60) were the presets before the flank; session 25 reran it with the flank (docs/fork_accuracy.md).

    .venv/bin/python scripts/dev/auto_latent_planted.py        # auto_latent
    .venv/bin/python scripts/dev/auto_latent_planted.py auto   # auto on the raw embedding
"""

import sys

import numpy as np

from lerobot_fork.core.config import get_preset
from lerobot_fork.core.detectors import mine_auto
from lerobot_fork.core.synthetic import embedded_task

config = get_preset("auto" if sys.argv[1:] == ["auto"] else "auto_latent")  # the presets as they are now
rng = np.random.default_rng(0)
worst = []
for _ in range(60):
    seed, pairs = int(rng.integers(0, 10000)), int(rng.integers(6, 16))
    dim, nuisance, noise = int(rng.choice([32, 128, 512])), float(rng.uniform(0, 3)), float(rng.uniform(0.0, 0.5))
    task = embedded_task(seed, pairs=pairs, dim=dim, nuisance=nuisance, noise=noise)
    err = mine_auto([p[:4] for p in task], config).tau_f - np.array([p[4] for p in task])
    worst.append(int(err.max()))
    if err.max() > 2:
        print(f"late: seed {seed} pairs {pairs} dim {dim} nuisance {nuisance:.2f} noise {noise:.2f} errors {err}")
late = np.array(worst) > 2
print(f"phase_bins {config.phase_bins}: {late.sum()} of 60 tasks with a fork late by > 2 (worst {max(worst)})")
