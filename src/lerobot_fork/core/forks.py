"""What every detector returns (PairFork, BatchForks) and the input checks and packing they share."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lerobot_fork.errors import ForkError

SIGNALS = ("d_o", "d_a", "d_plus", "score_raw", "score")


@dataclass(frozen=True, eq=False)
class PairFork:
    """The mined fork of one pair. Signal arrays cover the valid success indices 0 .. n-1."""

    pair_id: object
    ts: int  # success length
    tf: int  # failure length
    tau_s: int  # fork index in the success
    tau_f: int  # fork index in the failure, = jmap[tau_s] (action_onset, auto: the detected frame, see their modules)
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

    @property
    def score_max(self) -> float:
        return float(self.score.max())

    @property
    def score_median(self) -> float:
        return float(np.median(self.score))

    def copy(self) -> PairFork:
        """The same fork owning its arrays (not views into a BatchForks)."""
        return PairFork(**{name: getattr(self, name).copy() if isinstance(getattr(self, name), np.ndarray)
                           else getattr(self, name) for name in self.__dataclass_fields__})


@dataclass(frozen=True, slots=True)  # slots: one per mined pair, kept until the table is written
class ForkSummary:
    """A PairFork's scalars, what the truncation table keeps of each pair (no signal arrays)."""

    pair_id: object
    ts: int
    tf: int
    tau_s: int
    tau_f: int
    keep_len: int
    fallback: bool
    score_max: float
    score_median: float

    @classmethod
    def of(cls, fork: PairFork) -> ForkSummary:
        return cls(fork.pair_id, fork.ts, fork.tf, fork.tau_s, fork.tau_f, fork.keep_len, fork.fallback,
                   fork.score_max, fork.score_median)

    @property
    def fork_time(self) -> float:
        return self.tau_f / self.tf


_SUMMARY_INTS = ("ts", "tf", "tau_s", "tau_f", "keep_len")


class ForkTable(Mapping):
    """The ForkSummary of many pairs as columns [P] (pair_id and the ints int64, fallback bool, the scores float64):
    a mapping {pair id: ForkSummary} with integer pair ids, in row order. A ForkSummary and its dict entry cost
    about 0.25 KB a pair; the columns 65 B."""

    __slots__ = ("_index", "fallback", "keep_len", "pair_id", "score_max", "score_median", "tau_f", "tau_s", "tf",
                 "ts")
    FIELDS = ("pair_id", *_SUMMARY_INTS, "fallback", "score_max", "score_median")

    def __init__(self, pair_id, ts, tf, tau_s, tau_f, keep_len, fallback, score_max, score_median):
        for name, value in zip(self.FIELDS, (pair_id, ts, tf, tau_s, tau_f, keep_len)):
            object.__setattr__(self, name, np.asarray(value, np.int64).reshape(-1))
        self.fallback = np.asarray(fallback, bool).reshape(-1)
        self.score_max = np.asarray(score_max, np.float64).reshape(-1)
        self.score_median = np.asarray(score_median, np.float64).reshape(-1)
        self._index = None  # (sorted pair ids, their rows), made on the first lookup

    @classmethod
    def of(cls, forks) -> ForkTable:
        """`forks` itself, or the table of a BatchForks, of PairForks / ForkSummaries, or of {pid: ForkSummary}."""
        if isinstance(forks, cls):
            return forks
        if isinstance(forks, BatchForks):
            n = len(forks)
            score_max, score_median = np.empty(n), np.empty(n)
            for k in range(n):
                fork = forks[k]
                score_max[k], score_median[k] = fork.score_max, fork.score_median
            return cls(forks.pair_ids, forks.ts, forks.tf, forks.tau_s, forks.tau_f, forks.keep_len,
                       forks.fallback, score_max, score_median)
        forks = list(forks.values() if isinstance(forks, Mapping) else forks)
        return cls(*([getattr(f, name) for f in forks] for name in cls.FIELDS))

    @classmethod
    def concat(cls, tables) -> ForkTable:
        tables = list(tables)
        if not tables:
            return cls(*([] for _ in cls.FIELDS))
        return cls(*(np.concatenate([getattr(t, name) for t in tables]) for name in cls.FIELDS))

    def take(self, rows) -> ForkTable:
        """The table of `rows` (an index array or a bool mask), in that order."""
        return ForkTable(*(getattr(self, name)[rows] for name in self.FIELDS))

    def rows(self, pair_ids) -> np.ndarray:
        """[n] int64 row of each of `pair_ids`, -1 where the table has none."""
        if self._index is None:
            order = np.argsort(self.pair_id, kind="stable")
            self._index = self.pair_id[order], order
        ids, order = self._index
        pair_ids = np.asarray(pair_ids, np.int64).reshape(-1)
        at = np.minimum(np.searchsorted(ids, pair_ids), max(len(ids) - 1, 0))
        found = (at < len(ids)) & (ids[at] == pair_ids) if len(ids) else np.zeros(len(pair_ids), bool)
        return np.where(found, order[at] if len(ids) else 0, -1)

    def __getitem__(self, pair_id) -> ForkSummary:
        if isinstance(pair_id, (bool, np.bool_)) or not isinstance(pair_id, (int, np.integer)):
            raise KeyError(pair_id)
        k = int(self.rows([pair_id])[0])
        if k < 0:
            raise KeyError(pair_id)
        return ForkSummary(int(self.pair_id[k]), *(int(getattr(self, n)[k]) for n in _SUMMARY_INTS),
                           bool(self.fallback[k]), float(self.score_max[k]), float(self.score_median[k]))

    def __iter__(self):
        return iter(self.pair_id.tolist())

    def __len__(self) -> int:
        return len(self.pair_id)


@dataclass(frozen=True, eq=False)
class BatchForks(Sequence):
    """Forks of many pairs; per-pair scalars as arrays, `forks[k]` a PairFork (views, no copy)."""

    pair_ids: list
    config: object  # the detector's config
    ts: np.ndarray  # [P]
    tf: np.ndarray  # [P]
    tau_s: np.ndarray  # [P]
    tau_f: np.ndarray  # [P]
    keep_len: np.ndarray  # [P]
    fallback: np.ndarray  # [P] bool
    n_valid: np.ndarray  # [P]
    offsets: np.ndarray  # [P+1] into the flat arrays below (success frames)
    flat: dict  # name -> [sum Ts] arrays: jmap, d_o, d_a, d_plus, score_raw, score, candidates
    calibration: object = None  # what a self-calibrating detector (auto) learned on these data; None otherwise

    def __len__(self):
        return len(self.pair_ids)

    def __getitem__(self, k):
        if not isinstance(k, (int, np.integer)):
            raise TypeError("BatchForks indices are integers")
        if k < 0:
            k += len(self)
        a, n = self.offsets[k], self.n_valid[k]
        sig = {name: self.flat[name][a:a + n] for name in (*SIGNALS, "candidates")}
        return PairFork(
            pair_id=self.pair_ids[k], ts=int(self.ts[k]), tf=int(self.tf[k]), tau_s=int(self.tau_s[k]),
            tau_f=int(self.tau_f[k]), keep_len=int(self.keep_len[k]), fallback=bool(self.fallback[k]),
            jmap=self.flat["jmap"][a:self.offsets[k + 1]], **sig,
        )


def empty_signals(total: int) -> dict:
    """The flat arrays of a BatchForks over `total` success frames, zeroed."""
    return {**{name: np.zeros(total) for name in SIGNALS}, "candidates": np.zeros(total, np.bool_),
            "jmap": np.zeros(total, np.int64)}


def batch_forks(pair_ids, config, ts, tf, offsets, flat, n_valid, tau_s, tau_f, fallback,
                calibration=None) -> BatchForks:
    """The BatchForks of a detector's results; each failure keeps min(tf, max(min_prefix, tau_f)) frames."""
    if (n_valid == 0).any():
        k = int(np.argmax(n_valid == 0))
        raise ForkError(f"pair {pair_ids[k]}: no aligned index leaves room for the action chunk and the "
                        f"future offset (alignment {config.align})")
    keep = np.minimum(tf, np.maximum(config.min_prefix, tau_f))
    return BatchForks(pair_ids, config, ts, tf, tau_s, tau_f, keep, fallback, n_valid, offsets, flat, calibration)


def _as_2d(x, name, pair_id):
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ForkError(f"pair {pair_id}: {name} must be [T, D], got shape {np.shape(x)}", key=name)
    return arr


def check_pairs(pairs, pair_ids, min_length: int) -> list:
    """Validate shapes and lengths of every pair -> [(obs_s, act_s, obs_f, act_f)] float64 [T, D] arrays; errors
    name the pair and the array."""
    if len(pair_ids) != len(pairs):
        raise ForkError(f"{len(pairs)} pairs but {len(pair_ids)} pair ids")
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
            if t < min_length:
                raise ForkError(f"pair {pid}: the {role} has {t} frames; the miner needs at least "
                                f"chunk + future = {min_length}")
    return arrays


def pack_pairs(pairs, pair_ids, min_length: int):
    """Checked pairs packed end to end -> (obs_s, act_s, obs_f, act_f, len_s [P], len_f [P], pair_ids)."""
    pair_ids = list(range(len(pairs))) if pair_ids is None else list(pair_ids)
    arrays = check_pairs(pairs, pair_ids, min_length)
    ts = np.array([len(a[0]) for a in arrays], np.int64)
    tf = np.array([len(a[2]) for a in arrays], np.int64)
    return (*(np.concatenate([a[r] for a in arrays]) for r in range(4)), ts, tf, pair_ids)


def _check_finite(flat, offsets, pair_ids, name):
    if np.isfinite(flat.sum()):  # fast path: a NaN or inf anywhere makes the sum non-finite
        return
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        frame = int(np.argmax(bad))
        k = int(np.searchsorted(offsets, frame, side="right") - 1)
        raise ForkError(f"pair {pair_ids[k]}: {name} holds NaN or inf at frame {frame - offsets[k]}", key=name)


def packed_inputs(obs_s, act_s, obs_f, act_f, len_s, len_f, pair_ids: Sequence | None, min_length: int,
                  checked: bool):
    """Packed pairs (obs_s [sum Ts, D], act_s [sum Ts, A], obs_f [sum Tf, D], act_f [sum Tf, A]) as contiguous
    float64 [T, D] arrays, their lengths and offsets -> (flat [4], ts, tf, off_s, off_f, pair_ids). Lengths are
    checked unless `checked` (pack_pairs did it); finiteness always."""
    ts, tf = np.asarray(len_s, np.int64), np.asarray(len_f, np.int64)
    pair_ids = list(range(len(ts))) if pair_ids is None else list(pair_ids)
    flat = [np.ascontiguousarray(x, np.float64) for x in (obs_s, act_s, obs_f, act_f)]
    flat = [x[:, None] if x.ndim == 1 else x for x in flat]
    if not checked:
        if not (len(ts) == len(tf) == len(pair_ids)) or len(ts) == 0:
            raise ForkError(f"need as many success lengths, failure lengths and pair ids, got {len(ts)}, "
                            f"{len(tf)}, {len(pair_ids)} (at least one)")
        if (flat[0].shape[0], flat[1].shape[0]) != (ts.sum(),) * 2 or \
                (flat[2].shape[0], flat[3].shape[0]) != (tf.sum(),) * 2:
            raise ForkError("packed arrays do not hold sum(len_s) success and sum(len_f) failure frames")
        short = np.flatnonzero((ts < min_length) | (tf < min_length))
        if len(short):
            k = int(short[0])
            raise ForkError(f"pair {pair_ids[k]}: {ts[k]} success / {tf[k]} failure frames; the miner needs at "
                            f"least chunk + future = {min_length}")
    off_s = np.concatenate([[0], np.cumsum(ts)])
    off_f = np.concatenate([[0], np.cumsum(tf)])
    for r, name in enumerate(("obs_s", "act_s", "obs_f", "act_f")):
        _check_finite(flat[r], off_s if r < 2 else off_f, pair_ids, name)
    return flat, ts, tf, off_s, off_f, pair_ids


def observation_columns(x: np.ndarray, dims, name: str) -> np.ndarray:
    """x [T, D] restricted to the columns `dims` (a config knob, None = all), contiguous."""
    if dims is None:
        return x
    cols = np.asarray(dims, np.int64)
    if len(cols) and cols.max() >= x.shape[1]:
        raise ForkError(f"{name} {tuple(dims)} name columns beyond the {x.shape[1]} observation columns", key=name)
    return np.ascontiguousarray(x[:, cols])


def action_columns(continuous, discrete, adim: int, names: str = "action columns", key: str = "action"):
    """-> (continuous, discrete) int64 action column indices; continuous None = every column not discrete."""
    disc = tuple(int(c) for c in discrete)
    cont = tuple(c for c in range(adim) if c not in disc) if continuous is None else tuple(int(c) for c in continuous)
    bad = [c for c in (*cont, *disc) if not 0 <= c < adim]
    if bad:
        raise ForkError(f"{names} {bad} are not among the {adim} action columns", key=key)
    if set(cont) & set(disc):
        raise ForkError(f"{names} {sorted(set(cont) & set(disc))} are both continuous and discrete", key=key)
    return np.asarray(cont, np.int64), np.asarray(disc, np.int64)
