"""The paper's fork miner (Sec. III-C) on one success/failure pair, or on many at once (compiled loops over all
pairs: align and compute the signals, then score and select). The other detectors (core/detectors.py) return the
same BatchForks."""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from lerobot_fork.core.config import MinerConfig
from lerobot_fork.core.forks import (
    BatchForks,
    PairFork,
    batch_forks,
    empty_signals,
    pack_pairs,
    packed_inputs,
)
from lerobot_fork.core.score import fork_score_scaled, quantile_sorted, smooth
from lerobot_fork.core.select import SELECTION_CODES, candidate_mask_sorted, select_fork
from lerobot_fork.core.signals import aligned_signals

__all__ = ["BatchForks", "PairFork", "mine_packed", "mine_pair", "mine_pairs"]


@numba.njit(cache=True)
def _paper_fork(d_o, d_a, d_p, width, qs, qo, qp, rule, use_a, use_s, use_f, raw, sm, mask):
    """Score, smooth, gate and select on one pair's signals [n]; writes raw, sm, mask [n] -> (index, fallback)."""
    so, sp = np.sort(d_o), np.sort(d_p)
    m = quantile_sorted(sp, 0.5)
    mad = np.median(np.abs(d_p - m))
    raw[:] = fork_score_scaled(d_o, d_a, d_p, use_a, use_s, use_f, quantile_sorted(so, 0.5), m, mad)
    sm[:] = smooth(raw, width)
    mask[:] = candidate_mask_sorted(sm, d_o, d_p, qs, qo, qp, so, sp)
    return select_fork(sm, mask, rule)


@numba.njit(cache=True)
def _select_batch(off_s, n_valid, width, qs, qo, qp, rule, use_a, use_s, use_f, d_o, d_a, d_p, raw, sm, mask,
                  idx_out, fb_out):
    for k in range(off_s.shape[0] - 1):
        a, n = off_s[k], n_valid[k]
        if n > 0:
            idx_out[k], fb_out[k] = _paper_fork(d_o[a:a + n], d_a[a:a + n], d_p[a:a + n], width, qs, qo, qp, rule,
                                                use_a, use_s, use_f, raw[a:a + n], sm[a:a + n], mask[a:a + n])


def _q(value):
    return -1.0 if value is None else float(value)


def mine_pairs(pairs: Sequence, config: MinerConfig = MinerConfig(), pair_ids: Sequence | None = None) -> BatchForks:
    """Mine every pair (obs_s [Ts, D], act_s [Ts, A], obs_f [Tf, D], act_f [Tf, A]) in compiled loops.
    Another detector's config (OnsetConfig, ...) goes to that detector (core/detectors.py).

    >>> rng = np.random.default_rng(0)
    >>> obs = rng.normal(size=(60, 3)).cumsum(0); act = np.zeros((60, 2))
    >>> act_f = act.copy(); act_f[30:] = 1.0  # the failure acts differently from frame 30
    >>> obs_f = obs.copy(); obs_f[31:] += np.arange(1, 30)[:, None]
    >>> mine_pairs([(obs, act, obs_f, act_f)])[0].tau_f in range(25, 33)
    True
    """
    if not isinstance(config, MinerConfig):
        from lerobot_fork.core.detectors import mine

        return mine(pairs, config, pair_ids)
    *flat, ts, tf, pair_ids = pack_pairs(pairs, pair_ids, config.min_length)
    return mine_packed(*flat, ts, tf, config, pair_ids, checked=True)


def mine_packed(obs_s, act_s, obs_f, act_f, len_s, len_f, config: MinerConfig = MinerConfig(),
                pair_ids: Sequence | None = None, *, checked: bool = False) -> BatchForks:
    """`mine_pairs` on pairs already packed end to end: obs_s [sum Ts, D], act_s [sum Ts, A],
    obs_f [sum Tf, D], act_f [sum Tf, A], with len_s [P] and len_f [P] the attempt lengths (no copy)."""
    flat, ts, tf, off_s, off_f, pair_ids = packed_inputs(obs_s, act_s, obs_f, act_f, len_s, len_f, pair_ids,
                                                         config.min_length, checked)
    out = empty_signals(int(off_s[-1]))
    n_valid, idx, fallback = np.zeros(len(ts), np.int64), np.zeros(len(ts), np.int64), np.zeros(len(ts), np.bool_)
    aligned_signals(*flat, off_s, off_f, config.align == "dtw", config.dtw_radius, config.dtw_step == "slope2",
                    config.chunk, config.future, out["jmap"], out["d_o"], out["d_a"], out["d_plus"], n_valid)
    _select_batch(off_s, n_valid, config.smooth_width, _q(config.score_quantile), _q(config.state_quantile),
                  _q(config.future_quantile), SELECTION_CODES[config.selection], config.use_action, config.use_state,
                  config.use_future, out["d_o"], out["d_a"], out["d_plus"], out["score_raw"], out["score"],
                  out["candidates"], idx, fallback)
    tau_f = out["jmap"][off_s[:-1] + idx]
    return batch_forks(pair_ids, config, ts, tf, off_s, out, n_valid, idx, tau_f, fallback)


def mine_pair(obs_s, act_s, obs_f, act_f, config: MinerConfig = MinerConfig(), pair_id=None) -> PairFork:
    """Mine the fork of one pair (see `mine_pairs`; any detector's config)."""
    return mine_pairs([(obs_s, act_s, obs_f, act_f)], config, [0 if pair_id is None else pair_id])[0]
