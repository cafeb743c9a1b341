"""Development (issue 13, session 24): how often auto_latent (default) or auto (`auto`) dates a planted fork late by
more than 2 on 60 random embedded planted tasks (`embedded_task` of tests/core/test_auto_latent.py: 6-16 pairs,
32-512 latent columns, per-episode constants 0-3x the path, per-frame noise 0-0.5).

    .venv/bin/python scripts/dev/auto_latent_planted.py        # auto_latent
    .venv/bin/python scripts/dev/auto_latent_planted.py auto   # auto on the raw embedding
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "core"))
from test_auto_latent import LATENT, _errors, embedded_task

from lerobot_fork.core.auto import AutoConfig

config = AutoConfig() if sys.argv[1:] == ["auto"] else LATENT
rng = np.random.default_rng(0)
worst = []
for _ in range(60):
    seed, pairs = int(rng.integers(0, 10000)), int(rng.integers(6, 16))
    dim, nuisance, noise = int(rng.choice([32, 128, 512])), float(rng.uniform(0, 3)), float(rng.uniform(0.0, 0.5))
    _, err = _errors(embedded_task(seed, pairs=pairs, dim=dim, nuisance=nuisance, noise=noise), config)
    worst.append(int(err.max()))
    if err.max() > 2:
        print(f"late: seed {seed} pairs {pairs} dim {dim} nuisance {nuisance:.2f} noise {noise:.2f} errors {err}")
late = np.array(worst) > 2
print(f"phase_bins {config.phase_bins}: {late.sum()} of 60 tasks with a fork late by > 2 (worst {max(worst)})")
