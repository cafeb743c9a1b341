"""Success -> failure index maps j(i) (paper Sec. III-B).

time: j(i) = round(i (Tf - 1) / (Ts - 1)).
dtw:  banded dynamic time warping over observations z-scored per pair (each dimension by the mean and std of
      both attempts' frames pooled; a constant dimension contributes 0), squared Euclidean local cost, steps
      (1,0) (0,1) (1,1). The Sakoe-Chiba band of `radius` is centred on the normalized-time diagonal
      c(i) = i (Tf-1)/(Ts-1), not on i = j, so a path exists whatever |Ts - Tf| is (a plain band around i = j
      has none once |Ts - Tf| > radius; tslearn and dtaidistance widen it by |Ts - Tf| instead). The band is
      at least as wide as the diagonal's slope, so consecutive rows always overlap. The path is turned into a
      map by taking, for each success index, the rounded mean of the failure indices it is matched to, then a
      running maximum (monotonized).
"""

from __future__ import annotations

import math

import numba
import numpy as np


def time_map(ts: int, tf: int) -> np.ndarray:
    """[Ts] int64 map of success index i to failure index round(i (Tf-1)/(Ts-1)) (half to even, as numpy)."""
    if ts == 1:
        return np.zeros(1, dtype=np.int64)
    return np.rint(np.arange(ts) * ((tf - 1) / (ts - 1))).astype(np.int64)


@numba.njit(cache=True)
def zscore_pair(obs_s, obs_f):
    """Normalize both attempts by the per-dimension mean/std of their pooled frames ([Ts, D], [Tf, D])."""
    ts, tf, dim = obs_s.shape[0], obs_f.shape[0], obs_s.shape[1]
    xs = np.empty((ts, dim))
    xf = np.empty((tf, dim))
    for k in range(dim):
        mean = (obs_s[:, k].sum() + obs_f[:, k].sum()) / (ts + tf)
        var = (((obs_s[:, k] - mean) ** 2).sum() + ((obs_f[:, k] - mean) ** 2).sum()) / (ts + tf)
        std = math.sqrt(var)
        inv = 1.0 / std if std > 1e-12 * (1.0 + abs(mean)) else 0.0  # constant dimension -> 0
        xs[:, k] = (obs_s[:, k] - mean) * inv
        xf[:, k] = (obs_f[:, k] - mean) * inv
    return xs, xf


@numba.njit(cache=True)
def band_halfwidth(ts, tf, radius):
    slope = (tf - 1) / (ts - 1) if ts > 1 else 0.0
    return max(radius, int(math.ceil(slope)))


@numba.njit(cache=True)
def _dtw_band_map(x, y, halfwidth):  # x [Ts, D], y [Tf, D] -> [Ts] int64
    ts, tf, dim = x.shape[0], y.shape[0], x.shape[1]
    slope = (tf - 1) / (ts - 1) if ts > 1 else 0.0
    lo = np.empty(ts, np.int64)
    hi = np.empty(ts, np.int64)
    for i in range(ts):
        c = i * slope
        lo[i] = max(0, int(math.ceil(c - halfwidth)))
        hi[i] = min(tf - 1, int(math.floor(c + halfwidth)))
    lo[0] = 0
    hi[ts - 1] = tf - 1
    width = 2 * halfwidth + 2
    inf = np.inf
    acc = np.full((ts, width), inf)  # acc[i, j - lo[i]]
    move = np.zeros((ts, width), np.int8)  # 0 diag, 1 up (i-1, j), 2 left (i, j-1)
    for i in range(ts):
        for j in range(lo[i], hi[i] + 1):
            d = 0.0
            for k in range(dim):
                t = x[i, k] - y[j, k]
                d += t * t
            if i == 0 and j == 0:
                acc[0, 0] = d
                continue
            best, arg = inf, 0
            if i > 0 and lo[i - 1] <= j - 1 <= hi[i - 1]:
                v = acc[i - 1, j - 1 - lo[i - 1]]
                if v < best:
                    best, arg = v, 0
            if i > 0 and lo[i - 1] <= j <= hi[i - 1]:
                v = acc[i - 1, j - lo[i - 1]]
                if v < best:
                    best, arg = v, 1
            if j > lo[i]:
                v = acc[i, j - 1 - lo[i]]
                if v < best:
                    best, arg = v, 2
            acc[i, j - lo[i]] = best + d
            move[i, j - lo[i]] = arg
    # backtrack, accumulating the matched failure indices per success row
    jsum = np.zeros(ts)
    jcnt = np.zeros(ts)
    i, j = ts - 1, tf - 1
    while True:
        jsum[i] += j
        jcnt[i] += 1
        if i == 0 and j == 0:
            break
        m = move[i, j - lo[i]]
        if m == 0:
            i -= 1
            j -= 1
        elif m == 1:
            i -= 1
        else:
            j -= 1
    out = np.empty(ts, np.int64)
    run = 0
    for i in range(ts):
        v = int(np.rint(jsum[i] / jcnt[i]))
        run = max(run, v)
        out[i] = run
    return out


@numba.njit(cache=True)
def dtw_map_nb(obs_s, obs_f, radius):
    xs, xf = zscore_pair(obs_s, obs_f)
    return _dtw_band_map(xs, xf, band_halfwidth(xs.shape[0], xf.shape[0], radius))


def dtw_map(obs_s: np.ndarray, obs_f: np.ndarray, radius: int = 25) -> np.ndarray:
    """[Ts] int64 monotone map from banded DTW over z-scored observations (see module doc)."""
    return dtw_map_nb(np.ascontiguousarray(obs_s, np.float64), np.ascontiguousarray(obs_f, np.float64), int(radius))


def align(obs_s: np.ndarray, obs_f: np.ndarray, kind: str = "time", radius: int = 25) -> np.ndarray:
    if kind == "time":
        return time_map(len(obs_s), len(obs_f))
    return dtw_map(obs_s, obs_f, radius)
