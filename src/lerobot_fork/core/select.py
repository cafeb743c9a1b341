"""Fork selection (paper Sec. III-C): the earliest index in the top score quintile whose current-state distance
is at most its 60th percentile and whose future divergence is at least its 70th percentile; the score argmax
when no index passes. Quantiles are numpy's default (linear interpolation) over the valid range; a gate given
as a negative quantile is off. Ties in an argmax go to the earliest index."""

from __future__ import annotations

import numba
import numpy as np

from lerobot_fork.core.score import quantile_sorted

EARLIEST, ARGMAX_CANDIDATE, ARGMAX = 0, 1, 2
SELECTION_CODES = {"earliest": EARLIEST, "argmax_candidate": ARGMAX_CANDIDATE, "argmax": ARGMAX}


@numba.njit(cache=True)
def candidate_mask(score, d_o, d_p, q_score, q_state, q_future):
    if score.shape[0] == 0:
        return np.ones(0, np.bool_)
    return candidate_mask_sorted(score, d_o, d_p, q_score, q_state, q_future, np.sort(d_o), np.sort(d_p))


@numba.njit(cache=True)
def candidate_mask_sorted(score, d_o, d_p, q_score, q_state, q_future, d_o_sorted, d_p_sorted):
    """The gates, given d_o and d_+ already sorted (the miner sorts each once for scales and gates)."""
    n = score.shape[0]
    mask = np.ones(n, np.bool_)
    if q_score >= 0:
        t = quantile_sorted(np.sort(score), q_score)
        for i in range(n):
            mask[i] &= score[i] >= t
    if q_state >= 0:
        t = quantile_sorted(d_o_sorted, q_state)
        for i in range(n):
            mask[i] &= d_o[i] <= t
    if q_future >= 0:
        t = quantile_sorted(d_p_sorted, q_future)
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

