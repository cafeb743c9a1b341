"""lerobot's per-episode stats of numeric features, bit-identical, computed for all features at once.

Why this reimplements lerobot: `compute_episode_stats` -> `get_feature_stats` -> `RunningQuantileStats` has
no batch or vectorised path. Per feature and per dimension it builds 5000+1 bin edges, runs one 5000-bin
`np.histogram` and, per quantile, a cumsum over the 5000 bins and a search, all from Python. For a low-dim
RoboMimic conversion (37 dimensions per frame) that dominated the fast writer's time (1.6 of 3.0 s for
200 demos). `numeric_episode_stats` returns the same arrays, to the bit and with the same dtypes:

- min, max, mean, std come from the same numpy calls on the same arrays as lerobot (their rounding
  depends on the array's shape and strides, so they are computed feature by feature, as lerobot does).
- The quantiles need no histogram. With edges e [5001] (lerobot's `np.linspace`) and the n values of
  one dimension sorted as s, the histogram's cumsum is C[k] = #{x < e[k+1]} for k < 4999 and
  C[4999] = n (e[0] <= min, e[5000] >= max). lerobot takes the first k with C[k] >= t (t = q * n);
  C holds integers, so that is the first k with #{x < e[k+1]} >= ceil(t), i.e. with e[k+1] > s[ceil(t) - 1].
  One search of that value in the edges, two counts in s (C[k - 1], C[k]) and lerobot's interpolation
  give the quantile. The searches run for all dimensions of all features together (`_BinEdges.search`, `_count_below`).

Anything outside that derivation (fewer than 2 frames, non-numeric dtypes, non-finite values or edges)
goes to lerobot's own `get_feature_stats`. `tests/datasets/test_fast_stats.py` compares the two exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from lerobot.datasets.compute_stats import DEFAULT_QUANTILES, get_feature_stats

BINS = 5000  # RunningQuantileStats' default num_quantile_bins, which get_feature_stats uses
_QUANTILE_KEYS = [f"q{int(q * 100):02d}" for q in DEFAULT_QUANTILES]


def numeric_episode_stats(columns: Mapping[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """`compute_episode_stats(columns, features)` for numeric (bool, int, float) features, keys in order.

    Each column is one episode of one feature, [T] or [T, ...] (lerobot reduces over all axes but the last).

    >>> stats = numeric_episode_stats({"x": np.array([1.0, 2.0, 4.0], dtype=np.float32)})
    >>> stats["x"]["max"], stats["x"]["count"]
    (array([4.], dtype=float32), array([3]))
    """
    stats: dict[str, dict[str, np.ndarray]] = {}
    groups: dict[tuple, list[tuple[str, np.ndarray]]] = {}  # (dtype, rows) -> [(key, batch [rows, D])]
    for key, array in columns.items():
        array = np.asarray(array)
        if array.ndim == 0 or array.shape[0] < 2 or array.dtype.kind not in "biuf":
            stats[key] = _lerobot_stats(array)
            continue
        # RunningQuantileStats.update, step by step
        batch = array.reshape(-1, array.shape[-1]) if array.ndim > 1 else array.reshape(-1, 1)  # [rows, D]
        batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
        if not np.isfinite(batch).all():
            stats[key] = _lerobot_stats(array)
            continue
        rows = batch.shape[0]
        mean, mean_sq = np.mean(batch, axis=0), np.mean(batch**2, axis=0)  # [D]
        # lerobot's running update then adds (mean - mean) * 1 = +0.0: a no-op, np.mean's sum starts at +0.0
        stats[key] = {
            "min": np.min(batch, axis=0),
            "max": np.max(batch, axis=0),
            "mean": mean,
            "std": np.sqrt(np.maximum(0, mean_sq - mean**2)),
            "count": np.array([array.shape[0]]),
        }
        groups.setdefault((batch.dtype, rows), []).append((key, batch))

    for members in groups.values():
        batch = np.concatenate([b for _, b in members], axis=1)  # [rows, sum D]
        lows = np.concatenate([stats[k]["min"] for k, _ in members])
        highs = np.concatenate([stats[k]["max"] for k, _ in members])
        quantiles = _histogram_quantiles(batch, lows, highs)
        start = 0
        for key, b in members:
            if quantiles is None:
                stats[key] = _lerobot_stats(np.asarray(columns[key]))
                continue
            values, from_edge = quantiles
            part = slice(start, start + b.shape[1])
            start += b.shape[1]
            for name, value, edge in zip(_QUANTILE_KEYS, values[:, part], from_edge[:, part], strict=True):
                # lerobot's np.array(list of scalars): edge values keep the edges' dtype, interpolated
                # ones are float64, a mix is float64
                stats[key][name] = value.astype(b.dtype) if edge.all() else value
    return {key: stats[key] for key in columns}


def _histogram_quantiles(
    batch: np.ndarray, lows: np.ndarray, highs: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """RunningQuantileStats' quantiles of each column of `batch` [n, D] (its min `lows`, max `highs` [D]).

    Returns (values [Q, D] float64, from_edge [Q, D]: lerobot returned a bin edge rather than an
    interpolated float64), or None where lerobot's edges would not be finite and increasing.
    """
    n, dims = batch.shape
    edges = _BinEdges(lows, highs)
    if not edges.valid:
        return None
    ordered = np.sort(batch, axis=0)  # [n, D]
    targets = [q * n for q in DEFAULT_QUANTILES]  # lerobot's target_count
    needed = np.array([math.ceil(t) for t in targets])  # C[k] >= t  <=>  C[k] >= ceil(t); 1 <= needed <= n
    idx = edges.search(ordered[needed - 1]) - 1  # [Q, D] first k with e[k+1] > s[ceil(t) - 1]
    idx = np.minimum(idx, BINS - 1)  # none below the last bin: C[BINS - 1] = n >= t
    left, right = edges.at(idx), edges.at(idx + 1)  # [Q, D]
    counts = _count_below(ordered, np.concatenate([left, right]))  # #{x < e}, [2Q, D]
    before = counts[: len(idx)].astype(np.float64)  # C[idx - 1]
    through = np.where(idx < BINS - 1, counts[len(idx) :], n).astype(np.float64)  # C[idx]
    in_bin = through - before
    with np.errstate(divide="ignore", invalid="ignore"):
        # lerobot's order of operations: edges[idx] + fraction * (edges[idx + 1] - edges[idx])
        interpolated = left + (np.array(targets)[:, None] - before) / in_bin * (right - left)
    first = edges.at(np.zeros(dims, dtype=np.intp))  # [D]
    values = np.where(idx == 0, first, np.where(in_bin == 0, left, interpolated))
    return values, (idx == 0) | (in_bin == 0)


class _BinEdges:
    """RunningQuantileStats' edges np.linspace(low - 1e-10, high + 1e-10, BINS + 1) per dimension, evaluated
    only where needed, with np.linspace's own arithmetic (in the batch dtype): y[k] = k * step + start,
    or (k / BINS) * delta + start where step = delta / BINS is 0, and y[BINS] = stop.

    Both formulas increase with k (rounding is monotone and step, delta >= 0), so the edges are
    increasing if y[BINS - 1] <= stop: lerobot's np.histogram raises otherwise.
    """

    def __init__(self, lows: np.ndarray, highs: np.ndarray):  # [D] each
        self.start, self.stop = lows - 1e-10, highs + 1e-10  # as lerobot's numpy scalars: the batch dtype
        self.delta = self.stop - self.start
        self.step = self.delta / BINS
        self.zero_step = self.step == 0
        self._cols = np.arange(len(lows))
        finite = (
            np.isfinite(self.start).all() and np.isfinite(self.stop).all() and np.isfinite(self.step).all()
        )
        self.valid = bool(finite and (self.at(np.full(len(lows), BINS - 1)) <= self.stop).all())

    def at(self, k: np.ndarray) -> np.ndarray:
        """Edge k[..., j] of dimension j. k [..., D] integers in [0, BINS]."""
        kf = k.astype(self.start.dtype)
        with np.errstate(invalid="ignore", over="ignore"):
            y = np.where(self.zero_step, kf / BINS * self.delta, kf * self.step) + self.start
        return np.where(k == BINS, self.stop, y)

    def search(self, values: np.ndarray) -> np.ndarray:
        """np.searchsorted(edges[:, j], values[..., j], "right") for every dimension j. values [Q, D]."""
        lo = np.zeros(values.shape, dtype=np.intp)
        hi = np.full(values.shape, BINS + 1, dtype=np.intp)
        for _ in range((BINS + 1).bit_length()):  # each pass at least halves hi - lo
            mid = (lo + hi) // 2
            go_right = self.at(np.minimum(mid, BINS)) <= values
            still = lo < hi
            lo = np.where(still & go_right, mid + 1, lo)
            hi = np.where(still & ~go_right, mid, hi)
        return lo


def _count_below(ordered: np.ndarray, values: np.ndarray) -> np.ndarray:
    """#{x in ordered[:, j] : x < values[i, j]}: np.searchsorted(..., "left") for every column j at once.

    ordered [n, D] ascending along axis 0, values [Q, D] -> [Q, D] counts (a binary search).
    """
    n = ordered.shape[0]
    cols = np.arange(ordered.shape[1])
    lo = np.zeros(values.shape, dtype=np.intp)
    hi = np.full(values.shape, n, dtype=np.intp)
    for _ in range(n.bit_length()):  # each pass at least halves hi - lo
        mid = (lo + hi) // 2
        probe = ordered[np.minimum(mid, n - 1), cols]
        go_right = probe < values
        still = lo < hi
        lo = np.where(still & go_right, mid + 1, lo)
        hi = np.where(still & ~go_right, mid, hi)
    return lo


def _lerobot_stats(array: np.ndarray) -> dict[str, np.ndarray]:
    return get_feature_stats(array, axis=0, keepdims=array.ndim == 1)


class StatsFold:
    """lerobot's running fold of per-episode stats, `acc = s if acc is None else aggregate_stats([acc, s])`
    (as `LeRobotDatasetMetadata.save_episode` does), bit-identical, at a fraction of its cost.

    Why: `aggregate_stats` validates, stacks and reduces every statistic of every feature from Python, about a
    millisecond per episode for a low-dim dataset (`benchmarks/bench_stats_fold.py`), i.e. tens of seconds of a
    20,000-episode write, all of it on the process that writes the metadata (the Ray engine's driver, which
    shares the cores with the workers). Its arithmetic
    on two stacked rows is elementwise (a two-row sum is one addition, a two-row min one `np.minimum`), so it
    can run on each statistic of all features at once, flattened and concatenated per group of features whose
    statistics have the same dtypes, in the same dtypes and the same order of operations. The first folds go
    through lerobot's function until the accumulator's dtypes stop changing (float32 means become float64 after
    the first); an episode whose stats look otherwise (other features, statistics, dtypes or shapes) goes
    through it too. `tests/datasets/test_fast_stats.py` compares the two exactly.
    """

    def __init__(self):
        self._acc, self._plan, self._flat = None, None, None

    def add(self, stats: dict) -> None:
        from lerobot.datasets.compute_stats import aggregate_stats

        if self._plan is not None:
            if self._plan.layout(stats) == self._plan.new_layout:
                self._flat = self._plan.fold(self._flat, stats)
                return
            self._acc, self._plan, self._flat = self._plan.unflatten(self._flat), None, None
        if self._acc is None:
            self._acc = stats
            return
        before = _signature(self._acc)
        self._acc = aggregate_stats([self._acc, stats])
        if _signature(self._acc) == before:
            self._plan = _FlatPlan.build(self._acc, stats)
            if self._plan is not None:
                self._flat, self._acc = self._plan.flatten(self._acc), None

    def result(self) -> dict | None:
        """The folded stats ({feature: {statistic: array}}), None before the first `add`."""
        return self._acc if self._plan is None else self._plan.unflatten(self._flat)


def _signature(stats: dict) -> tuple:
    """Features, statistics, dtypes and shapes, in sorted order (aggregate_stats orders its result by a set)."""
    return tuple(sorted((k, tuple(sorted((s, v.dtype.str, v.shape) for s, v in ft.items())))
                        for k, ft in stats.items()))


def _layout(stats: dict, promote: dict) -> tuple:
    """_signature in the dict's own order (cheaper; episodes' stats come in one order). promote: {(feature,
    statistic): dtype} statistics whose dtype counts as its common dtype with that one."""
    return tuple((k, tuple((s, _promoted(v.dtype, promote.get((k, s))), v.shape) for s, v in ft.items()))
                 for k, ft in stats.items())


def _promoted(dtype, to) -> str:
    return dtype.str if to is None else np.result_type(dtype, to).str


def _is_quantile(name: str) -> bool:
    return name.startswith("q") and name[1:].isdigit()


_MOMENTS = ("min", "max", "mean", "std", "count")


class _FlatPlan:
    """Where each feature's statistics sit in the flat arrays of its group (features with equal dtypes)."""

    def __init__(self, groups, shapes, new_layout, promote):
        self.groups = groups  # [(features, sizes [n] int, quantile keys)]
        self.shapes = shapes  # {feature: shape of its statistics}
        self.new_layout = new_layout  # what an episode's stats must look like to be folded here
        # Quantiles: lerobot's fold casts both rows to their common dtype before any arithmetic, and the
        # accumulated quantiles are float64 after the first fold, so an episode's float32 or float64 quantiles
        # fold alike (lerobot's per-episode quantiles come in either, depending on the values).
        self.promote = promote  # {(feature, quantile): the accumulator's dtype}

    def layout(self, stats: dict) -> tuple:
        return _layout(stats, self.promote)

    @classmethod
    def build(cls, acc: dict, new: dict):
        """The plan for folding stats shaped like `new` into `acc`, or None where the flat form does not apply."""
        if set(acc) != set(new):
            return None
        groups, shapes = {}, {}
        promote = {(k, s): v.dtype for k, ft in acc.items() for s, v in ft.items()
                   if _is_quantile(s) and isinstance(v, np.ndarray) and v.dtype == np.float64}
        for key in sorted(acc):
            a, b = acc[key], new[key]
            names = list(a)
            quantiles = tuple(sorted(s for s in names if _is_quantile(s)))
            if set(names) != set(_MOMENTS) | set(quantiles) or set(b) != set(names):
                return None
            shape = a["mean"].shape
            arrays = [v for s, v in (*a.items(), *b.items()) if s != "count"]
            if any(not isinstance(v, np.ndarray) or v.shape != shape or v.dtype.kind not in "biuf" for v in arrays):
                return None
            if a["count"].shape != (1,) or b["count"].shape != (1,) or len(shape) == 0:
                return None
            profile = (quantiles, tuple((s, a[s].dtype.str, _promoted(b[s].dtype, promote.get((key, s))))
                                        for s in sorted(names)))
            groups.setdefault(profile, []).append(key)
            shapes[key] = shape
        plan = [(tuple(keys), np.array([int(np.prod(shapes[k])) for k in keys]), profile[0])
                for profile, keys in groups.items()]
        return cls(plan, shapes, _layout(new, promote), promote)

    def flatten(self, stats: dict) -> list[dict]:
        return [_gather(stats, keys, quantiles) for keys, _, quantiles in self.groups]

    def unflatten(self, flat: list[dict]) -> dict:
        out = {}
        for (keys, sizes, _), arrays in zip(self.groups, flat, strict=True):
            bounds = np.cumsum(sizes)[:-1]
            parts = {s: np.split(v, bounds) for s, v in arrays.items() if s != "count"}
            for k, key in enumerate(keys):
                out[key] = {s: parts[s][k].reshape(self.shapes[key]) for s in parts}
                out[key]["count"] = arrays["count"][k:k + 1].copy()
        return out

    def fold(self, flat: list[dict], stats: dict) -> list[dict]:
        return [_fold_group(acc, _gather(stats, keys, quantiles), sizes)
                for (keys, sizes, quantiles), acc in zip(self.groups, flat, strict=True)]


def _gather(stats: dict, keys, quantiles) -> dict:
    out = {s: np.concatenate([stats[k][s].reshape(-1) for k in keys]) for s in (*_MOMENTS[:4], *quantiles)}
    out["count"] = np.concatenate([stats[k]["count"] for k in keys])
    return out


def _fold_group(a: dict, b: dict, sizes: np.ndarray) -> dict:
    """aggregate_feature_stats([a, b]) on flat arrays, operation for operation."""
    na, nb = np.repeat(a["count"], sizes), np.repeat(b["count"], sizes)  # the stacked counts, broadcast
    total = na + nb
    dtype = np.result_type(a["mean"], b["mean"])  # np.stack's common dtype
    mean_a, mean_b = a["mean"].astype(dtype, copy=False), b["mean"].astype(dtype, copy=False)
    mean = (mean_a * na + mean_b * nb) / total
    var_a, var_b = a["std"] ** 2, b["std"] ** 2
    dtype = np.result_type(var_a, var_b)
    var_a, var_b = var_a.astype(dtype, copy=False), var_b.astype(dtype, copy=False)
    var = ((var_a + (mean_a - mean) ** 2) * na + (var_b + (mean_b - mean) ** 2) * nb) / total
    out = {"min": np.minimum(*_common(a["min"], b["min"])), "max": np.maximum(*_common(a["max"], b["max"])),
           "mean": mean, "std": np.sqrt(var), "count": a["count"] + b["count"]}
    for s, q in a.items():
        if s not in out:
            qa, qb = _common(q, b[s])
            out[s] = (qa * na + qb * nb) / total
    return out


def _common(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dtype = np.result_type(a, b)
    return a.astype(dtype, copy=False), b.astype(dtype, copy=False)
