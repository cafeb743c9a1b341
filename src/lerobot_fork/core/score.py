"""Fork score, paper eq. (1), and its smoothing.

    r(i) = d_a(i) * exp(-d_o(i) / sigma_o) * sigmoid((d_+(i) - m_+) / mad_+)

sigma_o = median d_o, m_+ = median d_+, mad_+ = median |d_+ - m_+|, all over the valid range. A factor that is
switched off in the config is replaced by 1. Degenerate scales take their limits, so no NaN can arise:
sigma_o = 0 gives exp(-d_o/sigma_o) = 1 where d_o = 0 and 0 elsewhere; mad_+ = 0 gives the step function
1 where d_+ > m_+, 1/2 where d_+ = m_+, 0 where d_+ < m_+. Identical attempts therefore score 0 everywhere.

Smoothing: centred moving average of `width` frames, frames [i - width//2, i + (width-1)//2]; at the edges
the average runs over the frames that exist (the window shrinks, no zero padding).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _sigmoid(z):
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


@numba.njit(cache=True)
def quantile_sorted(a, q):
    """numpy's default (linear) quantile of an already sorted, non-empty array."""
    pos = q * (a.shape[0] - 1)
    lo = int(math.floor(pos))
    if lo >= a.shape[0] - 1:
        return a[a.shape[0] - 1]
    return a[lo] + (a[lo + 1] - a[lo]) * (pos - lo)


@numba.njit(cache=True)
def fork_score(d_o, d_a, d_p, use_action, use_state, use_future):
    """-> raw score [n] from the three signals [n] (eq. 1)."""
    if d_o.shape[0] == 0:
        return np.ones(0)
    m = np.median(d_p)
    return fork_score_scaled(d_o, d_a, d_p, use_action, use_state, use_future,
                             np.median(d_o), m, np.median(np.abs(d_p - m)))


@numba.njit(cache=True)
def fork_score_scaled(d_o, d_a, d_p, use_action, use_state, use_future, sigma, m, mad):
    """eq. (1) with its scales sigma_o, m_+, mad_+ given."""
    n = d_o.shape[0]
    r = np.ones(n)
    if use_action:
        for i in range(n):
            r[i] *= d_a[i]
    if use_state:
        for i in range(n):
            if sigma > 0:
                r[i] *= math.exp(-d_o[i] / sigma)
            elif d_o[i] > 0:
                r[i] = 0.0
    if use_future:
        for i in range(n):
            if mad > 0:
                r[i] *= _sigmoid((d_p[i] - m) / mad)
            elif d_p[i] < m:
                r[i] = 0.0
            elif d_p[i] == m:
                r[i] *= 0.5
    return r


@numba.njit(cache=True)
def smooth(x, width):
    """Centred moving average with shrinking edge windows (see module doc). [n] -> [n]."""
    n = x.shape[0]
    out = np.empty(n)
    left, right = width // 2, (width - 1) // 2
    csum = np.zeros(n + 1)
    for i in range(n):
        csum[i + 1] = csum[i] + x[i]
    for i in range(n):
        a, b = max(0, i - left), min(n, i + right + 1)
        out[i] = (csum[b] - csum[a]) / (b - a)
    return out
