"""Success -> failure index maps j(i) (paper Sec. III-B).

time: j(i) = round(i (Tf - 1) / (Ts - 1)).
dtw:  banded dynamic time warping over observations z-scored per pair (each dimension by the mean and std of
      both attempts' frames pooled; a constant dimension contributes 0), squared Euclidean local cost.
      Step pattern `symmetric` (default): steps (1,1) (1,0) (0,1). With it, a failure that drifts away after
      its fork can be matched to a long run of failure frames at one success frame, so the map may jump by
      tens of frames right at the fork. `slope2`: steps (1,1) (1,2) (2,1), the cell passed over counted, so
      the local slope stays in [1/2, 2] (no jumps; on planted synthetic pairs it is not more accurate, since
      the path then follows the drift at slope 2). When the lengths differ by more than 2x (no slope2 path),
      `symmetric` is used. The Sakoe-Chiba band of `radius` is centred on the normalized-time diagonal
      c(i) = i (Tf-1)/(Ts-1), not on i = j, so a path exists whatever |Ts - Tf| is (a plain band around i = j
      has none once |Ts - Tf| > radius; tslearn and dtaidistance widen it by |Ts - Tf| instead). The band is
      at least as wide as the diagonal's slope, so consecutive rows always overlap. The path is turned into a
      map by taking, for each success index, the first (smallest) failure index it is matched to, then a running
      maximum (monotonized; the first matches of a DTW path are already non-decreasing). So j(0) = 0, and a
      success frame matched to a run of slower failure frames maps to where the failure reaches it.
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
def _band(ts, tf, halfwidth):
    slope = (tf - 1) / (ts - 1) if ts > 1 else 0.0
    lo = np.empty(ts, np.int64)
    hi = np.empty(ts, np.int64)
    for i in range(ts):
        c = i * slope
        lo[i] = max(0, int(math.ceil(c - halfwidth)))
        hi[i] = min(tf - 1, int(math.floor(c + halfwidth)))
    lo[0] = 0
    hi[ts - 1] = tf - 1
    return lo, hi


@numba.njit(cache=True)
def _dtw_band_map(x, y, halfwidth, slope2):  # x [Ts, D], y [Tf, D] -> [Ts] int64, or [0] if no path
    """Banded DTW. Steps (1,1) (1,0) (0,1), or with slope2 (1,1) (1,2) (2,1) counting the cell passed over,
    which keeps the local slope of the path within [1/2, 2]."""
    ts, tf, dim = x.shape[0], y.shape[0], x.shape[1]
    lo, hi = _band(ts, tf, halfwidth)
    inf = np.inf
    cost = np.full((ts, tf), inf)
    for i in range(ts):
        for j in range(lo[i], hi[i] + 1):
            d = 0.0
            for k in range(dim):
                t = x[i, k] - y[j, k]
                d += t * t
            cost[i, j] = d
    acc = np.full((ts, tf), inf)
    move = np.zeros((ts, tf), np.int8)  # 0 (1,1); 1 (1,0); 2 (0,1); 3 (1,2); 4 (2,1)
    acc[0, 0] = cost[0, 0]
    for i in range(ts):
        for j in range(lo[i], hi[i] + 1):
            if i == 0 and j == 0:
                continue
            best, arg = inf, 0
            if i > 0 and j > 0 and acc[i - 1, j - 1] < best:
                best, arg = acc[i - 1, j - 1], 0
            if slope2:
                if i > 0 and j > 1 and acc[i - 1, j - 2] + cost[i, j - 1] < best:
                    best, arg = acc[i - 1, j - 2] + cost[i, j - 1], 3
                if i > 1 and j > 0 and acc[i - 2, j - 1] + cost[i - 1, j] < best:
                    best, arg = acc[i - 2, j - 1] + cost[i - 1, j], 4
            else:
                if i > 0 and acc[i - 1, j] < best:
                    best, arg = acc[i - 1, j], 1
                if j > 0 and acc[i, j - 1] < best:
                    best, arg = acc[i, j - 1], 2
            acc[i, j] = best + cost[i, j]
            move[i, j] = arg
    if not acc[ts - 1, tf - 1] < inf:
        return np.zeros(0, np.int64)
    # backtrack; visiting j in decreasing order, the last one seen in a row is its first match
    first = np.empty(ts, np.int64)
    i, j = ts - 1, tf - 1
    while True:
        first[i] = j
        if i == 0 and j == 0:
            break
        m = move[i, j]
        if m == 0:
            i, j = i - 1, j - 1
        elif m == 1:
            i -= 1
        elif m == 2:
            j -= 1
        elif m == 3:
            first[i] = j - 1
            i, j = i - 1, j - 2
        else:
            first[i - 1] = j
            i, j = i - 2, j - 1
    out = np.empty(ts, np.int64)
    run = 0
    for i in range(ts):
        run = max(run, first[i])
        out[i] = run
    return out


@numba.njit(cache=True)
def time_map_nb(ts, tf):
    """`time_map` in compiled code."""
    out = np.empty(ts, np.int64)
    slope = (tf - 1) / (ts - 1) if ts > 1 else 0.0
    for i in range(ts):
        out[i] = int(np.rint(i * slope))
    return out


@numba.njit(cache=True)
def dtw_map_nb(obs_s, obs_f, radius, slope2):
    xs, xf = zscore_pair(obs_s, obs_f)
    hw = band_halfwidth(xs.shape[0], xf.shape[0], radius)
    if slope2:
        out = _dtw_band_map(xs, xf, hw, True)
        if out.shape[0] == xs.shape[0]:
            return out
    return _dtw_band_map(xs, xf, hw, False)


def dtw_map(obs_s: np.ndarray, obs_f: np.ndarray, radius: int = 25, step: str = "symmetric") -> np.ndarray:
    """[Ts] int64 monotone map from banded DTW over z-scored observations (see module doc)."""
    return dtw_map_nb(np.ascontiguousarray(obs_s, np.float64), np.ascontiguousarray(obs_f, np.float64),
                      int(radius), step == "slope2")


def align(obs_s: np.ndarray, obs_f: np.ndarray, kind: str = "time", radius: int = 25,
          step: str = "symmetric") -> np.ndarray:
    if kind == "time":
        return time_map(len(obs_s), len(obs_f))
    return dtw_map(obs_s, obs_f, radius, step)


@numba.njit(cache=True)
def dtw_ranges(x, y):
    """Unconstrained DTW of x [Tx, D] against y [Ty, D] (steps (1,1) (1,0) (0,1), squared Euclidean cost,
    both ends fixed) -> (lo, hi) [Tx] int64: the first and last y index the path matches to each x index.
    O(Tx Ty) time and memory; the caller z-scores (the action-onset rule aligns failure rows to success)."""
    tx, ty, dim = x.shape[0], y.shape[0], x.shape[1]
    acc = np.empty((tx, ty))
    yt = np.ascontiguousarray(y.T)  # [D, Ty]: a row of costs is summed over k in order, vectorized over j
    rows = np.empty((2, ty))
    for i0 in range(0, tx, 2):
        # the cost rows of x[i0] and x[i0 + 1] together: each load of yt serves both
        rows[:] = 0.0
        r0, r1 = rows[0], rows[1]
        pair = i0 + 1 < tx
        for k in range(dim):
            x0 = x[i0, k]
            x1 = x[i0 + 1, k] if pair else 0.0
            for j in range(ty):
                yk = yt[k, j]
                t0, t1 = x0 - yk, x1 - yk
                r0[j] += t0 * t0
                r1[j] += t1 * t1
        for i in range(i0, min(i0 + 2, tx)):
            row = rows[i - i0]
            for j in range(ty):
                d = row[j]
                if i == 0 and j == 0:
                    acc[i, j] = d
                elif i == 0:
                    acc[i, j] = acc[i, j - 1] + d
                elif j == 0:
                    acc[i, j] = acc[i - 1, j] + d
                else:
                    acc[i, j] = d + min(acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1])
    lo = np.full(tx, ty, np.int64)
    hi = np.full(tx, -1, np.int64)
    i, j = tx - 1, ty - 1
    while True:
        lo[i] = min(lo[i], j)
        hi[i] = max(hi[i], j)
        if i == 0 and j == 0:
            break
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            a, b, c = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]
            if a <= b and a <= c:
                i, j = i - 1, j - 1
            elif b <= c:
                i -= 1
            else:
                j -= 1
    return lo, hi
