"""Mine the fork of one success/failure pair, or of many at once (one compiled loop over all pairs)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from lerobot_fork.core.action_onset import mine_action_onset
from lerobot_fork.core.align import dtw_map_nb, zscore_pair
from lerobot_fork.core.config import MinerConfig
from lerobot_fork.core.score import fork_score_scaled, quantile_sorted, smooth
from lerobot_fork.core.select import ONSET, SELECTION_CODES, candidate_mask_sorted, onset_index, select_fork
from lerobot_fork.core.signals import fork_signals, valid_length
from lerobot_fork.errors import ForkError


@dataclass(frozen=True, eq=False)
class PairFork:
    """The mined fork of one pair. Signal arrays cover the valid success indices 0 .. n-1."""

    pair_id: object
    ts: int  # success length
    tf: int  # failure length
    tau_s: int  # fork index in the success
    tau_f: int  # fork index in the failure, = jmap[tau_s] (action_onset: the detected frame, see its module)
    keep_len: int  # frames of the failure kept: min(tf, max(min_prefix, tau_f))
    fallback: bool  # the gated candidate set was empty and the score argmax was used
    jmap: np.ndarray  # [ts] int64 aligned failure index of each success index
    d_o: np.ndarray  # [n] current-state distance
    d_a: np.ndarray  # [n] action-chunk distance
    d_plus: np.ndarray  # [n] future-state distance
    score_raw: np.ndarray  # [n] eq. (1)
    score: np.ndarray  # [n] smoothed score
    candidates: np.ndarray  # [n] bool, passes every gate

    @property
    def diverged(self) -> bool:
        """False when the score is 0 everywhere (identical attempts, or no action divergence)."""
        return bool(self.score.max() > 0)

    @property
    def fork_time(self) -> float:
        """Fork position in the failure as a fraction of its length."""
        return self.tau_f / self.tf


@numba.njit(cache=True)
def _divergence(os_, of_, jmap, n):
    """[n] distance of the aligned frames in the pair's z-scored observations (align.zscore_pair)."""
    xs, xf = zscore_pair(os_, of_)
    e = np.empty(n)
    for i in range(n):
        j = jmap[i]
        s = 0.0
        for k in range(xs.shape[1]):
            t = xs[i, k] - xf[j, k]
            s += t * t
        e[i] = math.sqrt(s)
    return e


@numba.njit(cache=True)
def _mine_one(os_, as_, of_, af_, jmap, chunk, future, width, qs, qo, qp, rule, use_a, use_s, use_f,
              onset_thr, onset_run):
    n = valid_length(jmap, os_.shape[0], of_.shape[0], chunk, future)
    d_o, d_a, d_p = fork_signals(os_, as_, of_, af_, jmap, n, chunk, future)
    if n == 0:
        e = np.zeros(0)
        return n, d_o, d_a, d_p, e, e, np.zeros(0, np.bool_), -1, False
    if rule == ONSET:  # score = z-scored state divergence; candidates = frames above the threshold
        raw = _divergence(os_, of_, jmap, n)
        sm = smooth(raw, width)
        idx, fallback = onset_index(sm, onset_thr, onset_run)
        return n, d_o, d_a, d_p, raw, sm, sm > onset_thr, idx, fallback
    so, sp = np.sort(d_o), np.sort(d_p)
    m = quantile_sorted(sp, 0.5)
    mad = np.median(np.abs(d_p - m))
    raw = fork_score_scaled(d_o, d_a, d_p, use_a, use_s, use_f, quantile_sorted(so, 0.5), m, mad)
    sm = smooth(raw, width)
    mask = candidate_mask_sorted(sm, d_o, d_p, qs, qo, qp, so, sp)
    idx, fallback = select_fork(sm, mask, rule)
    return n, d_o, d_a, d_p, raw, sm, mask, idx, fallback


@numba.njit(cache=True)
def _time_map_nb(ts, tf):
    out = np.empty(ts, np.int64)
    slope = (tf - 1) / (ts - 1) if ts > 1 else 0.0
    for i in range(ts):
        out[i] = int(np.rint(i * slope))
    return out


@numba.njit(cache=True)
def _mine_batch(obs_s, act_s, obs_f, act_f, off_s, off_f, use_dtw, radius, slope2, chunk, future, width,
                qs, qo, qp, rule, use_a, use_s, use_f, onset_thr, onset_run,
                jmaps, d_o, d_a, d_p, raw, sm, mask, n_out, idx_out, fb_out):
    for k in range(off_s.shape[0] - 1):
        a, b, c, d = off_s[k], off_s[k + 1], off_f[k], off_f[k + 1]
        os_, of_ = obs_s[a:b], obs_f[c:d]
        jm = dtw_map_nb(os_, of_, radius, slope2) if use_dtw else _time_map_nb(b - a, d - c)
        jmaps[a:b] = jm
        n, x0, x1, x2, x3, x4, x5, idx, fb = _mine_one(os_, act_s[a:b], of_, act_f[c:d], jm, chunk, future,
                                                        width, qs, qo, qp, rule, use_a, use_s, use_f,
                                                        onset_thr, onset_run)
        d_o[a:a + n] = x0
        d_a[a:a + n] = x1
        d_p[a:a + n] = x2
        raw[a:a + n] = x3
        sm[a:a + n] = x4
        mask[a:a + n] = x5
        n_out[k] = n
        idx_out[k] = idx
        fb_out[k] = fb


@numba.njit(cache=True)
def _mine_batch_action(obs_s, act_s, obs_f, act_f, off_s, off_f, use_dtw, dir_cols, disc_cols, eps, tol,
                       tol_disc, threshold, run, floor, raw_scale, rel_s, rel_f, rel_scale, use_cusum, reference,
                       height, jmaps, d_o, d_a, d_p, raw, sm, mask, n_out, idx_out, tau_f_out, fb_out):
    for k in range(off_s.shape[0] - 1):
        a, b, c, d = off_s[k], off_s[k + 1], off_f[k], off_f[k + 1]
        jm, x0, e, cand, tau_s, tau_f, fb = mine_action_onset(
            obs_s[a:b], act_s[a:b], obs_f[c:d], act_f[c:d], use_dtw, dir_cols, disc_cols, eps, tol, tol_disc,
            threshold, run, floor, raw_scale, rel_s[a:b], rel_f[c:d], rel_scale, use_cusum, reference, height)
        jmaps[a:b] = jm
        d_o[a:b] = x0
        d_a[a:b] = e
        d_p[a:b] = 0.0
        raw[a:b] = e
        sm[a:b] = e
        mask[a:b] = cand
        n_out[k] = b - a
        idx_out[k] = tau_s
        tau_f_out[k] = tau_f
        fb_out[k] = fb


def _action_columns(config, adim):
    disc = tuple(config.discrete_action_dims)
    dirs = tuple(d for d in range(adim) if d not in disc) if config.action_dims is None else config.action_dims
    bad = [d for d in (*dirs, *disc) if d >= adim]
    if bad:
        raise ForkError(f"action_dims / discrete_action_dims name columns {bad} beyond the {adim} action columns",
                        key="action_dims")
    return np.asarray(dirs, np.int64), np.asarray(disc, np.int64)


def _relative_columns(config, obs_s, obs_f):
    """The observation columns of the relative-position term (config.relative_dims, of the full observation),
    contiguous; zero columns when there is none."""
    cols = np.asarray(config.relative_dims, np.int64)
    if len(cols) and cols.max() >= obs_s.shape[1]:
        raise ForkError(f"relative_dims {config.relative_dims} name columns beyond the {obs_s.shape[1]} observation "
                        "columns", key="relative_dims")
    return np.ascontiguousarray(obs_s[:, cols]), np.ascontiguousarray(obs_f[:, cols])


def _q(value):
    return -1.0 if value is None else float(value)


@dataclass(frozen=True, eq=False)
class BatchForks(Sequence):
    """Forks of many pairs; per-pair scalars as arrays, `forks[k]` a PairFork (views, no copy)."""

    pair_ids: list
    config: MinerConfig
    ts: np.ndarray  # [P]
    tf: np.ndarray  # [P]
    tau_s: np.ndarray  # [P]
    tau_f: np.ndarray  # [P]
    keep_len: np.ndarray  # [P]
    fallback: np.ndarray  # [P] bool
    n_valid: np.ndarray  # [P]
    offsets: np.ndarray  # [P+1] into the flat arrays below (success frames)
    flat: dict  # name -> [sum Ts] arrays: jmap, d_o, d_a, d_plus, score_raw, score, candidates

    def __len__(self):
        return len(self.pair_ids)

    def __getitem__(self, k):
        if not isinstance(k, (int, np.integer)):
            raise TypeError("BatchForks indices are integers")
        if k < 0:
            k += len(self)
        a, n = self.offsets[k], self.n_valid[k]
        sig = {name: self.flat[name][a:a + n] for name in ("d_o", "d_a", "d_plus", "score_raw", "score", "candidates")}
        return PairFork(
            pair_id=self.pair_ids[k], ts=int(self.ts[k]), tf=int(self.tf[k]), tau_s=int(self.tau_s[k]),
            tau_f=int(self.tau_f[k]), keep_len=int(self.keep_len[k]), fallback=bool(self.fallback[k]),
            jmap=self.flat["jmap"][a:self.offsets[k + 1]], **sig,
        )


def _as_2d(x, name, pair_id):
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ForkError(f"pair {pair_id}: {name} must be [T, D], got shape {np.shape(x)}", key=name)
    return arr


def _check_pairs(pairs, pair_ids, config):
    """Validate shapes, lengths and finiteness of every pair; errors name the pair and the array."""
    names = ("obs_s", "act_s", "obs_f", "act_f")
    arrays = [[_as_2d(x, names[r], pid) for r, x in enumerate(p)] for p, pid in zip(pairs, pair_ids)]
    if not arrays:
        raise ForkError("no pairs to mine")
    dim, adim = arrays[0][0].shape[1], arrays[0][1].shape[1]
    for (os_, as_, of_, af_), pid in zip(arrays, pair_ids):
        if os_.shape[1] != dim or of_.shape[1] != dim or as_.shape[1] != adim or af_.shape[1] != adim:
            raise ForkError(f"pair {pid}: observation/action dimensions differ from the first pair "
                            f"(obs {os_.shape[1]}/{of_.shape[1]} vs {dim}, action {as_.shape[1]}/{af_.shape[1]} vs {adim})")
        if len(os_) != len(as_) or len(of_) != len(af_):
            raise ForkError(f"pair {pid}: observation and action lengths differ "
                            f"(success {len(os_)}/{len(as_)}, failure {len(of_)}/{len(af_)})")
        for role, t in (("success", len(os_)), ("failure", len(of_))):
            if t < config.min_length:
                raise ForkError(f"pair {pid}: the {role} has {t} frames; the miner needs at least "
                                f"chunk + future = {config.min_length}")
    return arrays


def _check_finite(flat, offsets, pair_ids, name):
    if np.isfinite(flat.sum()):  # fast path: a NaN or inf anywhere makes the sum non-finite
        return
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        frame = int(np.argmax(bad))
        k = int(np.searchsorted(offsets, frame, side="right") - 1)
        raise ForkError(f"pair {pair_ids[k]}: {name} holds NaN or inf at frame {frame - offsets[k]}", key=name)


def mine_pairs(pairs: Sequence, config: MinerConfig = MinerConfig(), pair_ids: Sequence | None = None) -> BatchForks:
    """Mine every pair (obs_s [Ts, D], act_s [Ts, A], obs_f [Tf, D], act_f [Tf, A]) in one compiled loop.

    >>> rng = np.random.default_rng(0)
    >>> obs = rng.normal(size=(60, 3)).cumsum(0); act = np.zeros((60, 2))
    >>> act_f = act.copy(); act_f[30:] = 1.0  # the failure acts differently from frame 30
    >>> obs_f = obs.copy(); obs_f[31:] += np.arange(1, 30)[:, None]
    >>> mine_pairs([(obs, act, obs_f, act_f)])[0].tau_f in range(25, 33)
    True
    """
    pair_ids = list(range(len(pairs))) if pair_ids is None else list(pair_ids)
    if len(pair_ids) != len(pairs):
        raise ForkError(f"{len(pairs)} pairs but {len(pair_ids)} pair ids")
    arrays = _check_pairs(pairs, pair_ids, config)
    ts = np.array([len(a[0]) for a in arrays], np.int64)
    tf = np.array([len(a[2]) for a in arrays], np.int64)
    flat = [np.concatenate([a[r] for a in arrays]) for r in range(4)]
    return mine_packed(*flat, ts, tf, config, pair_ids, checked=True)


def mine_packed(obs_s, act_s, obs_f, act_f, len_s, len_f, config: MinerConfig = MinerConfig(),
                pair_ids: Sequence | None = None, *, checked: bool = False) -> BatchForks:
    """`mine_pairs` on pairs already packed end to end: obs_s [sum Ts, D], act_s [sum Ts, A],
    obs_f [sum Tf, D], act_f [sum Tf, A], with len_s [P] and len_f [P] the attempt lengths (no copy)."""
    ts, tf = np.asarray(len_s, np.int64), np.asarray(len_f, np.int64)
    pair_ids = list(range(len(ts))) if pair_ids is None else list(pair_ids)
    flat_in = [np.ascontiguousarray(x, np.float64) for x in (obs_s, act_s, obs_f, act_f)]
    flat_in = [x[:, None] if x.ndim == 1 else x for x in flat_in]
    rel_s, rel_f = _relative_columns(config, flat_in[0], flat_in[2])
    if config.obs_dims is not None:
        dim = flat_in[0].shape[1]
        if max(config.obs_dims) >= dim:
            raise ForkError(f"obs_dims {config.obs_dims} name columns beyond the {dim} observation columns",
                            key="obs_dims")
        cols = np.asarray(config.obs_dims, np.int64)
        flat_in[0], flat_in[2] = (np.ascontiguousarray(flat_in[r][:, cols]) for r in (0, 2))
    if not checked:
        if not (len(ts) == len(tf) == len(pair_ids)) or len(ts) == 0:
            raise ForkError(f"need as many success lengths, failure lengths and pair ids, got {len(ts)}, "
                            f"{len(tf)}, {len(pair_ids)} (at least one)")
        if (flat_in[0].shape[0], flat_in[1].shape[0]) != (ts.sum(),) * 2 or \
                (flat_in[2].shape[0], flat_in[3].shape[0]) != (tf.sum(),) * 2:
            raise ForkError("packed arrays do not hold sum(len_s) success and sum(len_f) failure frames")
        short = np.flatnonzero((ts < config.min_length) | (tf < config.min_length))
        if len(short):
            k = int(short[0])
            raise ForkError(f"pair {pair_ids[k]}: {ts[k]} success / {tf[k]} failure frames; the miner needs at "
                            f"least chunk + future = {config.min_length}")
    off_s = np.concatenate([[0], np.cumsum(ts)])
    off_f = np.concatenate([[0], np.cumsum(tf)])
    for r, name in enumerate(("obs_s", "act_s", "obs_f", "act_f")):
        _check_finite(flat_in[r], off_s if r < 2 else off_f, pair_ids, name)

    total, npairs = int(off_s[-1]), len(ts)
    jmaps = np.zeros(total, np.int64)
    sig = [np.zeros(total) for _ in range(5)]
    mask = np.zeros(total, np.bool_)
    n_valid = np.zeros(npairs, np.int64)
    idx = np.zeros(npairs, np.int64)
    fallback = np.zeros(npairs, np.bool_)
    if config.selection == "action_onset":
        dirs, disc = _action_columns(config, flat_in[1].shape[1])
        tau_f = np.zeros(npairs, np.int64)
        _mine_batch_action(*flat_in, off_s, off_f, config.align == "dtw", dirs, disc, float(config.action_eps),
                           int(config.action_tolerance), int(config.discrete_tolerance),
                           float(config.onset_threshold), int(config.onset_run), float(config.onset_floor),
                           float(config.action_raw_scale), rel_s, rel_f, float(config.relative_scale),
                           config.onset_detector == "cusum",
                           float(config.cusum_reference), float(config.cusum_height),
                           jmaps, *sig, mask, n_valid, idx, tau_f, fallback)
    else:
        _mine_batch(*flat_in, off_s, off_f, config.align == "dtw", config.dtw_radius, config.dtw_step == "slope2",
                    config.chunk, config.future, config.smooth_width, _q(config.score_quantile),
                    _q(config.state_quantile), _q(config.future_quantile), SELECTION_CODES[config.selection],
                    config.use_action, config.use_state, config.use_future, float(config.onset_threshold),
                    int(config.onset_run), jmaps, *sig, mask, n_valid, idx, fallback)
        tau_f = jmaps[off_s[:-1] + idx]
    if (n_valid == 0).any():
        k = int(np.argmax(n_valid == 0))
        raise ForkError(f"pair {pair_ids[k]}: no aligned index leaves room for the action chunk and the "
                        f"future offset (alignment {config.align})")
    keep = np.minimum(tf, np.maximum(config.min_prefix, tau_f))
    flat = dict(zip(("d_o", "d_a", "d_plus", "score_raw", "score"), sig), candidates=mask, jmap=jmaps)
    return BatchForks(pair_ids, config, ts, tf, idx, tau_f, keep, fallback, n_valid, off_s, flat)


def mine_pair(obs_s, act_s, obs_f, act_f, config: MinerConfig = MinerConfig(), pair_id=None) -> PairFork:
    """Mine the fork of one pair (see `mine_pairs`)."""
    return mine_pairs([(obs_s, act_s, obs_f, act_f)], config, [0 if pair_id is None else pair_id])[0]
