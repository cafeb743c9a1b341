"""Divergence onset (not in the paper; docs/fork_accuracy.md): where the aligned states of the pair start to
drift apart for good.

1. Align each success frame to a failure frame (banded DTW over the pair's z-scored observations, or time), as
   the paper's miner does (align.py), over the `obs_dims` columns.
2. Divergence e(i) = distance of the aligned frames in those z-scored observations, smoothed over
   `smooth_width` frames.
3. Fork: from the first index i1 from which e stays above `onset_threshold` for `onset_run` frames (or to the
   end, if fewer are left), walk back while e was still rising: the last frame before the rise that crossed the
   threshold. With no such run, the walk starts from the argmax and the result counts as a fallback.

The paper's d_o, d_a and d_+ (chunk, future) are reported beside it and set the valid range, but do not select;
chunk = 1 and future = 0 let it cover every aligned frame (a failure that ends 13 frames after its fork keeps
its fork inside it). score_raw = e, score = smoothed e, candidates = score > onset_threshold.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np

from lerobot_fork.core.align import zscore_pair
from lerobot_fork.core.forks import (
    BatchForks,
    batch_forks,
    empty_signals,
    observation_columns,
    pack_pairs,
    packed_inputs,
)
from lerobot_fork.core.knobs import Knobs, check_alignment, check_columns, check_run, check_window
from lerobot_fork.core.score import smooth
from lerobot_fork.core.signals import aligned_signals


@dataclass(frozen=True)
class OnsetConfig(Knobs):
    onset_threshold: float = 1.5  # divergence level (z-units of the pair) that counts as diverged
    onset_run: int = 3  # ... once it stays above onset_threshold for this many aligned frames
    obs_dims: tuple[int, ...] | None = None  # observation columns read (alignment and divergence); None = all
    align: str = "dtw"  # dtw: banded DTW on z-scored observations; time: j(i) = round(i (Tf-1)/(Ts-1))
    dtw_radius: int = 25  # Sakoe-Chiba radius, around the normalized-time diagonal
    dtw_step: str = "symmetric"  # symmetric | slope2 (align.py)
    smooth_width: int = 1  # centred moving average of the divergence; 1 = none
    min_prefix: int = 12  # a failure keeps max(min_prefix, tau_f) frames (clipped to its length)
    chunk: int = 1  # H of the reported d_a; with future, the valid range (module doc)
    future: int = 0  # Delta of the reported d_+

    detector = "onset"
    legacy: ClassVar[dict] = {"selection": "onset"}  # hashes as the MinerConfig of selection "onset" did (knobs.py)

    def __post_init__(self):
        check_window(self)
        check_alignment(self)
        check_columns(self, "obs_dims", may_be_empty=False)
        check_run(self)

    @property
    def min_length(self) -> int:
        """Shortest attempt accepted: chunk + future frames."""
        return self.chunk + self.future


@numba.njit(cache=True)
def onset_index(e, threshold, run):
    """-> (index, fallback) of the divergence onset of e [n] (module doc, step 3).

    >>> onset_index(np.array([0.2, 0.1, 0.3, 0.9, 2.0, 2.5, 3.0, 0.4]), 1.5, 3)
    (1, False)
    """
    n = e.shape[0]
    start, count, first = -1, 0, -1
    for i in range(n):
        if e[i] > threshold:
            if count == 0:
                start = i
            count += 1
            if count >= run or i == n - 1:
                first = start
                break
        else:
            count = 0
    fallback = first < 0
    i = int(np.argmax(e)) if fallback else first
    while i > 0 and e[i - 1] < e[i]:
        i -= 1
    return i, fallback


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
def _onset_batch(obs_s, obs_f, off_s, off_f, n_valid, jmaps, width, threshold, run, raw, sm, mask, idx_out, fb_out):
    for k in range(off_s.shape[0] - 1):
        a, b, n = off_s[k], off_s[k + 1], n_valid[k]
        if n > 0:
            e = _divergence(obs_s[a:b], obs_f[off_f[k]:off_f[k + 1]], jmaps[a:b], n)
            s = smooth(e, width)
            raw[a:a + n] = e
            sm[a:a + n] = s
            mask[a:a + n] = s > threshold
            idx_out[k], fb_out[k] = onset_index(s, threshold, run)


def mine_onset(pairs: Sequence, config: OnsetConfig = OnsetConfig(), pair_ids: Sequence | None = None) -> BatchForks:
    """The divergence onset of every pair (obs_s [Ts, D], act_s [Ts, A], obs_f [Tf, D], act_f [Tf, A]), in
    compiled loops; reported like the paper's miner (core/mine.py)."""
    *packed, pair_ids = pack_pairs(pairs, pair_ids, config.min_length)
    flat, ts, tf, off_s, off_f, pair_ids = packed_inputs(*packed, pair_ids, config.min_length, checked=True)
    flat[0], flat[2] = (observation_columns(flat[r], config.obs_dims, "obs_dims") for r in (0, 2))
    out = empty_signals(int(off_s[-1]))
    n_valid, idx, fallback = np.zeros(len(ts), np.int64), np.zeros(len(ts), np.int64), np.zeros(len(ts), np.bool_)
    aligned_signals(*flat, off_s, off_f, config.align == "dtw", config.dtw_radius, config.dtw_step == "slope2",
                    config.chunk, config.future, out["jmap"], out["d_o"], out["d_a"], out["d_plus"], n_valid)
    _onset_batch(flat[0], flat[2], off_s, off_f, n_valid, out["jmap"], config.smooth_width,
                 float(config.onset_threshold), int(config.onset_run), out["score_raw"], out["score"],
                 out["candidates"], idx, fallback)
    return batch_forks(pair_ids, config, ts, tf, off_s, out, n_valid, idx, out["jmap"][off_s[:-1] + idx], fallback)
