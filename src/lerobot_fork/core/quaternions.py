"""Quaternion sign continuity. q and -q are one rotation, and simulators switch between them from one frame to
the next (robosuite's object-to-eef quaternion in generated Can pairs flips up to 29 times per episode). In a
Euclidean distance such a flip looks like a jump of up to 2 per component, which swamps d_o and d_+; the miner
therefore sees each quaternion block made continuous: frame t is negated when it points away from frame t-1."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def continuous_quaternions(x: np.ndarray, starts: Sequence[int]) -> np.ndarray:
    """Copy of x [T, D] where each 4-column block x[:, s:s+4] keeps dot(q_t, q_{t-1}) >= 0 (q_0 as given).

    >>> q = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [-0.9, 0.1, 0, 0]])
    >>> continuous_quaternions(q, [0])[:, 0].tolist()
    [1.0, 1.0, 0.9]
    """
    out = np.array(x, dtype=np.float64, copy=True)
    for s in starts:
        q = out[:, s:s + 4]  # [T, 4] view
        if q.shape[1] != 4:
            raise ValueError(f"quaternion block at column {s} does not fit in {x.shape[1]} columns")
        dots = np.einsum("ij,ij->i", q[1:], q[:-1])  # [T-1] raw consecutive agreement
        flips = np.concatenate([[1.0], np.where(dots < 0, -1.0, 1.0)])
        q *= np.cumprod(flips)[:, None]
    return out
