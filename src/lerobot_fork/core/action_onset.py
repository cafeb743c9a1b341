"""Action onset (not in the paper; docs/fork_accuracy.md): the first failure frame whose action the success
never took at the aligned state, and that keeps disagreeing.

1. Align each failure frame i to a range [lo(i), hi(i)] of success frames by unconstrained DTW over the
   pair's z-scored observations (align.dtw_ranges; `dtw_radius` and `dtw_step` are not used), or with time
   alignment to the one frame round(i (Ts-1)/(Tf-1)).
2. Behaviour divergence e(i) >= 0, the largest of
   - direction: min over success frames j in [lo - tol, hi + tol] of |u_f(i) - u_s(j)| / 2, with u = a / |a|
     over the `action_dims` columns, damped by m / (m + eps) where m = min(|a_f(i)|, |a_s(j)|), so that
     near-zero actions (hovering, settling) do not count as disagreement;
   - command: min over j in [lo - tol_d, hi + tol_d] of max over `discrete_dims` of
     |a_f(i) - a_s(j)| / (range of that column over both attempts) (a gripper that opens when the success
     kept it closed; the wider tolerance absorbs an open/close a frame or two apart).
   - size (`action_raw_scale` > 0): min over the same frames of |a_f(i) - a_s(j)| over `action_dims`, divided
     by the scale (a change of speed, or a re-aim while the command is clipped, keeps the direction);
   - relative position (`relative_dims` not empty): min over the same frames of |o_f(i) - o_s(j)| over those
     observation columns in their own units (e.g. the object relative to the gripper), / `relative_scale`.
   Taking the minimum over a few success frames forgives timing differences; a divergence that persists is
   a different behaviour.
3. Fork (`onset_detector` "run") = the first i from which e stays above `threshold` for `run` frames, walked
   back while e stays above `floor` (the divergence usually ramps up over a frame or two); ("cusum") = the
   first frame of the first CUSUM excursion of e above `cusum_reference` that accumulates `cusum_height`.
   No detection: argmax of e, as a fallback.

The miner reports these on the success axis like every other rule: for success frame j, jmap[j] = the first
failure frame matched to it, d_o[j] = the aligned z-scored state distance, d_a[j] = score[j] = e(jmap[j]),
d_+ = 0; tau_f is the detected failure frame and tau_s = lo(tau_f).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lerobot_fork.core.align import dtw_ranges, zscore_pair


@numba.njit(cache=True)
def behaviour_divergence(act_f, act_s, lo, hi, dir_cols, disc_cols, eps, tol, tol_disc, raw_scale, rel_f, rel_s,
                         rel_scale):
    """-> e [Tf] (see module doc). dir_cols / disc_cols: int64 column indices (either may be empty);
    raw_scale 0 leaves the action-size term out; rel_f [Tf, R] / rel_s [Ts, R]: the observation columns of the
    relative-position term (R = 0: no such term), in their own units, divided by rel_scale."""
    tf, ts = act_f.shape[0], act_s.shape[0]
    rel_cols = np.arange(rel_f.shape[1])
    nf = np.zeros(tf)
    ns = np.zeros(ts)
    for i in range(tf):
        for c in dir_cols:
            nf[i] += act_f[i, c] ** 2
        nf[i] = math.sqrt(nf[i])
    for j in range(ts):
        for c in dir_cols:
            ns[j] += act_s[j, c] ** 2
        ns[j] = math.sqrt(ns[j])
    span = np.zeros(disc_cols.shape[0])
    for q in range(disc_cols.shape[0]):
        c = disc_cols[q]
        mn = min(act_f[:, c].min(), act_s[:, c].min())
        mx = max(act_f[:, c].max(), act_s[:, c].max())
        span[q] = mx - mn
    e = np.zeros(tf)
    for i in range(tf):
        j0, j1 = max(lo[i] - tol, 0), min(hi[i] + tol, ts - 1)
        best_dir = 0.0
        if dir_cols.shape[0] > 0:
            best_dir = np.inf
            for j in range(j0, j1 + 1):
                m = min(nf[i], ns[j])
                if m <= 0.0:
                    d = 0.0
                else:
                    s = 0.0
                    for c in dir_cols:
                        t = act_f[i, c] / nf[i] - act_s[j, c] / ns[j]
                        s += t * t
                    d = 0.5 * math.sqrt(s) * m / (m + eps)
                best_dir = min(best_dir, d)
        best_disc = 0.0
        if disc_cols.shape[0] > 0:
            best_disc = np.inf
            for j in range(max(lo[i] - tol_disc, 0), min(hi[i] + tol_disc, ts - 1) + 1):
                d = 0.0
                for q in range(disc_cols.shape[0]):
                    if span[q] > 0.0:
                        d = max(d, abs(act_f[i, disc_cols[q]] - act_s[j, disc_cols[q]]) / span[q])
                best_disc = min(best_disc, d)
        e[i] = max(best_dir, best_disc)
        if raw_scale > 0.0 and dir_cols.shape[0] > 0:
            e[i] = max(e[i], _window_min_l2(act_f, act_s, i, j0, j1, dir_cols) / raw_scale)
        if rel_cols.shape[0] > 0:
            e[i] = max(e[i], _window_min_l2(rel_f, rel_s, i, j0, j1, rel_cols) / rel_scale)
    return e


@numba.njit(cache=True)
def _window_min_l2(x, y, i, j0, j1, cols):
    """min over j in [j0, j1] of |x[i, cols] - y[j, cols]| (L2)."""
    best = np.inf
    for j in range(j0, j1 + 1):
        r = 0.0
        for c in cols:
            r += (x[i, c] - y[j, c]) ** 2
        best = min(best, math.sqrt(r))
    return best


@numba.njit(cache=True)
def onset_above_floor(e, threshold, run, floor):
    """-> (index, fallback): first run of `run` frames above `threshold` (or one reaching the end), walked
    back while the previous frame is above `floor`; argmax of e (fallback) if there is none.

    >>> onset_above_floor(np.array([0.0, 0.05, 0.15, 0.3, 0.4, 0.5, 0.0]), 0.2, 3, 0.1)
    (2, False)
    """
    n = e.shape[0]
    count = 0
    for i in range(n):
        if e[i] > threshold:
            count += 1
            if count >= run or i == n - 1:
                k = i - count + 1
                while k > 0 and e[k - 1] > floor:
                    k -= 1
                return k, False
        else:
            count = 0
    return int(np.argmax(e)), True


@numba.njit(cache=True)
def cusum_onset(e, reference, height):
    """-> (index, fallback): one-sided CUSUM S_i = max(0, S_(i-1) + e_i - reference); at the first i with
    S_i > height, the first frame of that excursion (where S last left 0); argmax of e (fallback) if S never
    gets there. A sustained disagreement is found however it starts; a short or faint one is forgiven.

    >>> cusum_onset(np.array([0.0, 0.3, 0.0, 0.0, 0.2, 0.5, 0.6, 0.1]), 0.1, 0.8)
    (4, False)
    """
    s = 0.0
    start = 0
    for i in range(e.shape[0]):
        if s == 0.0:
            start = i
        s = max(0.0, s + e[i] - reference)
        if s > height:
            return start, False
    return int(np.argmax(e)), True


@numba.njit(cache=True)
def mine_action_onset(os_, as_, of_, af_, use_dtw, dir_cols, disc_cols, eps, tol, tol_disc, threshold, run,
                      floor, raw_scale, rel_s, rel_f, rel_scale, use_cusum, reference, height):
    """One pair -> (jmap [Ts], d_o [Ts], e_success [Ts], candidates [Ts], tau_s, tau_f, fallback).
    use_dtw False: failure frame i is matched to success frame round(i (Ts-1)/(Tf-1)) alone."""
    xs, xf = zscore_pair(os_, of_)
    if use_dtw:
        lo, hi = dtw_ranges(xf, xs)
    else:
        tf, ts = xf.shape[0], xs.shape[0]
        lo = np.zeros(tf, np.int64)
        for i in range(tf):
            lo[i] = int(np.rint(i * (ts - 1) / (tf - 1))) if tf > 1 else 0
        hi = lo.copy()
    e = behaviour_divergence(af_, as_, lo, hi, dir_cols, disc_cols, eps, tol, tol_disc, raw_scale, rel_f, rel_s,
                             rel_scale)
    if use_cusum:
        tau_f, fallback = cusum_onset(e, reference, height)
    else:
        tau_f, fallback = onset_above_floor(e, threshold, run, floor)
    ts = os_.shape[0]
    jmap = np.full(ts, -1, np.int64)
    for i in range(xf.shape[0]):
        for j in range(lo[i], hi[i] + 1):
            if jmap[j] < 0:
                jmap[j] = i
    last = 0
    for j in range(ts):  # success frames no failure frame was matched to (time map, Ts > Tf): carry forward
        if jmap[j] < 0:
            jmap[j] = last
        last = jmap[j]
    d_o = np.empty(ts)
    score = np.empty(ts)
    for j in range(ts):
        s = 0.0
        for k in range(xs.shape[1]):
            t = xs[j, k] - xf[jmap[j], k]
            s += t * t
        d_o[j] = math.sqrt(s)
        score[j] = e[jmap[j]]
    return jmap, d_o, score, score > (reference if use_cusum else threshold), lo[tau_f], tau_f, fallback
