"""One small generated Can Paired file shared by the simulation tests (2 pairs: toss and miss)."""

from __future__ import annotations

import pytest

PAIRS, SEED, MODES = 2, 7, ("toss", "miss")


@pytest.fixture(scope="session")
def paired_spec():
    """(pairs, seed, failure modes) of the shared file."""
    return PAIRS, SEED, MODES


@pytest.fixture(scope="session")
def paired_file(tmp_path_factory):
    """(path, stats) of a 2-pair low-dim file generated in this process (workers=1)."""
    from lerobot_fork.sim.generate import generate_can_paired

    path = tmp_path_factory.mktemp("can_paired") / "pairs.hdf5"
    stats = generate_can_paired(path, PAIRS, SEED, workers=1, failure_modes=MODES, progress=False)
    return path, stats
