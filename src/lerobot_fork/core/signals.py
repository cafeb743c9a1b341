"""The three fork signals of paper Sec. III-C on an aligned pair.

For success index i and aligned failure index j = j(i):
    d_o(i) = ||o^s_i - o^f_j||                     current-state proximity
    d_a(i) = ||a^s_{i:i+H} - a^f_{j:j+H}||         flattened action chunks of H frames
    d_+(i) = ||o^s_{i+Delta} - o^f_{j+Delta}||     future-state divergence
Valid range: every window must lie inside both attempts, i.e. i + r <= Ts - 1 and j(i) + r <= Tf - 1 with
r = max(H - 1, Delta). j is monotone, so the valid indices are a prefix 0 .. n-1 of the success; no padding
is invented near the ends. `valid_length` gives n.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lerobot_fork.core.align import dtw_map_nb, time_map_nb


@numba.njit(cache=True)
def valid_length(jmap, ts, tf, chunk, future):
    reach = max(chunk - 1, future)
    n = 0
    for i in range(ts):
        if i + reach > ts - 1 or jmap[i] + reach > tf - 1:
            break
        n += 1
    return n


@numba.njit(cache=True)
def fork_signals(obs_s, act_s, obs_f, act_f, jmap, n, chunk, future):
    """-> d_o, d_a, d_plus, each [n] float64, for obs [T, D] and actions [T, A] of both attempts."""
    d_o = np.empty(n)
    d_a = np.empty(n)
    d_p = np.empty(n)
    dim, adim = obs_s.shape[1], act_s.shape[1]
    for i in range(n):
        j = jmap[i]
        s = 0.0
        for k in range(dim):
            t = obs_s[i, k] - obs_f[j, k]
            s += t * t
        d_o[i] = math.sqrt(s)
        s = 0.0
        for h in range(chunk):
            for k in range(adim):
                t = act_s[i + h, k] - act_f[j + h, k]
                s += t * t
        d_a[i] = math.sqrt(s)
        s = 0.0
        for k in range(dim):
            t = obs_s[i + future, k] - obs_f[j + future, k]
            s += t * t
        d_p[i] = math.sqrt(s)
    return d_o, d_a, d_p


@numba.njit(cache=True)
def aligned_signals(obs_s, act_s, obs_f, act_f, off_s, off_f, use_dtw, radius, slope2, chunk, future, jmaps, d_o, d_a,
                    d_p, n_out):
    """Align every packed pair (banded DTW or time; offsets off_s, off_f [P+1]) into jmaps [sum Ts] and write its
    signals into the first n entries of its rows of d_o, d_a, d_p [sum Ts]; n_out [P] = the valid lengths n."""
    for k in range(off_s.shape[0] - 1):
        a, b, c, d = off_s[k], off_s[k + 1], off_f[k], off_f[k + 1]
        os_, of_ = obs_s[a:b], obs_f[c:d]
        jm = dtw_map_nb(os_, of_, radius, slope2) if use_dtw else time_map_nb(b - a, d - c)
        jmaps[a:b] = jm
        n = valid_length(jm, b - a, d - c, chunk, future)
        x0, x1, x2 = fork_signals(os_, act_s[a:b], of_, act_f[c:d], jm, n, chunk, future)
        d_o[a:a + n] = x0
        d_a[a:a + n] = x1
        d_p[a:a + n] = x2
        n_out[k] = n
