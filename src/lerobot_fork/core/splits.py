"""Pair-level train/held-out splits: a pair's two attempts always fall on the same side."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lerobot_fork.errors import ForkError


def split_pairs(pair_ids: Sequence, n_train: int, seed: int) -> tuple[list, list]:
    """Seeded permutation of the pair ids; the first `n_train` train, the rest held out (both sorted).

    >>> split_pairs(range(5), 3, seed=0) == split_pairs(range(5), 3, seed=0)
    True
    """
    ids = list(pair_ids)
    if len(set(ids)) != len(ids):
        raise ForkError("duplicate pair ids")
    if not 0 <= n_train <= len(ids):
        raise ForkError(f"n_train={n_train} but only {len(ids)} pairs")
    order = np.random.default_rng(seed).permutation(len(ids))
    train = sorted(ids[k] for k in order[:n_train])
    held = sorted(ids[k] for k in order[n_train:])
    return train, held
