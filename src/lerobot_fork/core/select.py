"""Fork selection (paper Sec. III-C): the earliest index in the top score quintile whose current-state distance
is at most its 60th percentile and whose future divergence is at least its 70th percentile; the score argmax
when no index passes. Quantiles are numpy's default (linear interpolation) over the valid range; a gate given
as a negative quantile is off. Ties in an argmax go to the earliest index."""

from __future__ import annotations

import numba
import numpy as np

EARLIEST, ARGMAX_CANDIDATE, ARGMAX = 0, 1, 2
SELECTION_CODES = {"earliest": EARLIEST, "argmax_candidate": ARGMAX_CANDIDATE, "argmax": ARGMAX}


@numba.njit(cache=True)
def candidate_mask(score, d_o, d_p, q_score, q_state, q_future):
    n = score.shape[0]
    mask = np.ones(n, np.bool_)
    if n == 0:
        return mask
    if q_score >= 0:
        t = np.quantile(score, q_score)
        for i in range(n):
            mask[i] &= score[i] >= t
    if q_state >= 0:
        t = np.quantile(d_o, q_state)
        for i in range(n):
            mask[i] &= d_o[i] <= t
    if q_future >= 0:
        t = np.quantile(d_p, q_future)
        for i in range(n):
            mask[i] &= d_p[i] >= t
    return mask


@numba.njit(cache=True)
def select_fork(score, mask, rule):
    """-> (index, fallback) where fallback is True when the candidate set was empty and argmax was used."""
    best = -1
    if rule != ARGMAX:
        for i in range(score.shape[0]):
            if mask[i]:
                if rule == EARLIEST:
                    return i, False
                if best < 0 or score[i] > score[best]:
                    best = i
        if best >= 0:
            return best, False
    return int(np.argmax(score)), rule != ARGMAX
