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

Reported on the success axis like the paper's miner: for success frame j, jmap[j] = the first
failure frame matched to it, d_o[j] = the aligned z-scored state distance, d_a[j] = score[j] = e(jmap[j]),
d_+ = 0; tau_f is the detected failure frame and tau_s = lo(tau_f).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np

from lerobot_fork.core.align import dtw_ranges, zscore_pair
from lerobot_fork.core.forks import (
    BatchForks,
    action_columns,
    batch_forks,
    empty_signals,
    observation_columns,
    pack_pairs,
    packed_inputs,
)
from lerobot_fork.core.knobs import Knobs, check_alignment, check_choice, check_columns, check_run
from lerobot_fork.errors import ForkError

ONSET_DETECTORS = ("run", "cusum")


@dataclass(frozen=True)
class ActionOnsetConfig(Knobs):
    onset_threshold: float = 0.2  # "run": divergence that counts as a disagreement ...
    onset_run: int = 3  # ... once it lasts this many failure frames
    onset_floor: float = 0.1  # "run": walk the onset back while the divergence stays above this
    action_dims: tuple[int, ...] | None = None  # action columns compared by direction; None = all not discrete
    discrete_action_dims: tuple[int, ...] = ()  # action columns compared as commands (e.g. the gripper)
    action_eps: float = 0.2  # action norm at which a direction disagreement counts half
    action_tolerance: int = 1  # success frames either side of the aligned range searched for the direction
    discrete_tolerance: int = 3  # ... and for the commands
    action_raw_scale: float = 0.0  # > 0: also |a_f - a_s| over action_dims / this (magnitude, not only direction)
    relative_dims: tuple[int, ...] = ()  # observation columns (e.g. object relative to the gripper) also compared
    relative_scale: float = 0.3  # ... as |o_f - o_s| in their own units / this, at the aligned success frames
    onset_detector: str = "run"  # run: onset_threshold for onset_run frames | cusum: cusum_reference/height
    cusum_reference: float = 0.12  # divergence that a CUSUM forgives per frame
    cusum_height: float = 1.6  # accumulated divergence above the reference that counts as a fork
    obs_dims: tuple[int, ...] | None = None  # observation columns aligned; None = all
    align: str = "dtw"  # dtw: unconstrained DTW (align.dtw_ranges) | time
    min_prefix: int = 12  # a failure keeps max(min_prefix, tau_f) frames (clipped to its length)

    detector = "action_onset"
    # hashes as the MinerConfig of selection "action_onset" did, whose presets had these (knobs.py)
    legacy: ClassVar[dict] = {"selection": "action_onset", "chunk": 1, "future": 0, "smooth_width": 1}
    min_length = 1  # shortest attempt accepted

    def __post_init__(self):
        check_alignment(self)
        check_columns(self, "obs_dims", may_be_empty=False)
        for name in ("action_dims", "discrete_action_dims", "relative_dims"):
            check_columns(self, name)
        if self.action_dims is not None and set(self.action_dims) & set(self.discrete_action_dims):
            raise ForkError(f"a column cannot be both direction-compared and discrete: {self.action_dims} "
                            f"and {self.discrete_action_dims}")
        if self.action_eps < 0 or self.action_tolerance < 0 or self.discrete_tolerance < 0 or self.min_prefix < 0:
            raise ForkError(f"action_eps, action_tolerance, discrete_tolerance and min_prefix must be >= 0, got "
                            f"{self.action_eps}, {self.action_tolerance}, {self.discrete_tolerance}, "
                            f"{self.min_prefix}")
        check_choice("onset_detector", self.onset_detector, ONSET_DETECTORS)
        if self.action_raw_scale < 0 or self.cusum_reference < 0 or not self.cusum_height > 0 or \
                not self.relative_scale > 0:
            raise ForkError(f"action_raw_scale >= 0, cusum_reference >= 0, cusum_height > 0 and relative_scale > 0 "
                            f"required, got {self.action_raw_scale}, {self.cusum_reference}, {self.cusum_height}, "
                            f"{self.relative_scale}")
        check_run(self)


@numba.njit(cache=True)
def command_spans(act_f, act_s, disc_cols):
    """[len(disc_cols)] range of each discrete action column over both attempts."""
    span = np.zeros(disc_cols.shape[0])
    for q in range(disc_cols.shape[0]):
        c = disc_cols[q]
        mn = min(act_f[:, c].min(), act_s[:, c].min())
        mx = max(act_f[:, c].max(), act_s[:, c].max())
        span[q] = mx - mn
    return span


@numba.njit(cache=True)
def command_disagreement(af_i, act_s, j0, j1, disc_cols, span):
    """min over success frames j in [j0, j1] (clipped) of max over the discrete columns of
    |af_i - act_s[j]| / span (0 without discrete columns)."""
    if disc_cols.shape[0] == 0:
        return 0.0
    best = np.inf
    for j in range(max(j0, 0), min(j1, act_s.shape[0] - 1) + 1):
        d = 0.0
        for q in range(disc_cols.shape[0]):
            if span[q] > 0.0:
                d = max(d, abs(af_i[disc_cols[q]] - act_s[j, disc_cols[q]]) / span[q])
        best = min(best, d)
    return best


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
    span = command_spans(act_f, act_s, disc_cols)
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
        best_disc = command_disagreement(act_f[i], act_s, lo[i] - tol_disc, hi[i] + tol_disc, disc_cols, span)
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
def _action_onset_one(os_, as_, of_, af_, use_dtw, dir_cols, disc_cols, eps, tol, tol_disc, threshold, run,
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


@numba.njit(cache=True)
def _action_onset_batch(obs_s, act_s, obs_f, act_f, off_s, off_f, use_dtw, dir_cols, disc_cols, eps, tol, tol_disc,
                        threshold, run, floor, raw_scale, rel_s, rel_f, rel_scale, use_cusum, reference, height, jmaps,
                        d_o, d_a, d_p, raw, sm, mask, idx_out, tau_f_out, fb_out):
    for k in range(off_s.shape[0] - 1):
        a, b, c, d = off_s[k], off_s[k + 1], off_f[k], off_f[k + 1]
        jm, x0, e, cand, tau_s, tau_f, fb = _action_onset_one(
            obs_s[a:b], act_s[a:b], obs_f[c:d], act_f[c:d], use_dtw, dir_cols, disc_cols, eps, tol, tol_disc,
            threshold, run, floor, raw_scale, rel_s[a:b], rel_f[c:d], rel_scale, use_cusum, reference, height)
        jmaps[a:b] = jm
        d_o[a:b] = x0
        d_a[a:b] = e
        d_p[a:b] = 0.0
        raw[a:b] = e
        sm[a:b] = e
        mask[a:b] = cand
        idx_out[k] = tau_s
        tau_f_out[k] = tau_f
        fb_out[k] = fb


def mine_action_onset(pairs: Sequence, config: ActionOnsetConfig = ActionOnsetConfig(),
                      pair_ids: Sequence | None = None) -> BatchForks:
    """The action onset of every pair (obs_s [Ts, D], act_s [Ts, A], obs_f [Tf, D], act_f [Tf, A]), in one
    compiled loop; reported on the success axis (module doc)."""
    *packed, pair_ids = pack_pairs(pairs, pair_ids, config.min_length)
    flat, ts, tf, off_s, off_f, pair_ids = packed_inputs(*packed, pair_ids, config.min_length, checked=True)
    rel_s, rel_f = (observation_columns(flat[r], config.relative_dims, "relative_dims") for r in (0, 2))
    flat[0], flat[2] = (observation_columns(flat[r], config.obs_dims, "obs_dims") for r in (0, 2))
    dirs, disc = action_columns(config.action_dims, config.discrete_action_dims, flat[1].shape[1],
                                "action_dims / discrete_action_dims columns", "action_dims")
    out = empty_signals(int(off_s[-1]))
    tau_s, tau_f, fallback = np.zeros(len(ts), np.int64), np.zeros(len(ts), np.int64), np.zeros(len(ts), np.bool_)
    _action_onset_batch(*flat, off_s, off_f, config.align == "dtw", dirs, disc, float(config.action_eps),
                        int(config.action_tolerance), int(config.discrete_tolerance), float(config.onset_threshold),
                        int(config.onset_run), float(config.onset_floor), float(config.action_raw_scale), rel_s,
                        rel_f, float(config.relative_scale), config.onset_detector == "cusum",
                        float(config.cusum_reference), float(config.cusum_height), out["jmap"], out["d_o"],
                        out["d_a"], out["d_plus"], out["score_raw"], out["score"], out["candidates"], tau_s, tau_f,
                        fallback)
    return batch_forks(pair_ids, config, ts, tf, off_s, out, ts.copy(), tau_s, tau_f, fallback)
