"""The no-copy route to fine-tuning on a curated dataset: a view of a LeRobotDataset that yields only the frames a
truncation table keeps, and a sampler over that view.

`FilteredDataset(dataset, table)` indexes into the wrapped `LeRobotDataset`; nothing is copied. Item `k` is the
`k`-th kept frame, counting `multiplicity` copies (episode order, copies of one episode next to each other, as
`lerobot-fork curate` writes them). An item is lerobot's own item for that frame, except that every
`delta_timestamps` query reaching past the episode's new end (`keep_len`) is clamped to the last kept frame and
flagged `<key>_is_pad = True`: exactly what lerobot does at a real episode end, and exactly the item a physically
truncated copy of the dataset would give (tests/curation/test_filter.py checks that, key by key).

Normalization statistics (`stats="kept"`, the default): lerobot-train normalizes with `dataset.meta.stats`, and
the curated-dataset route recomputes them over the frames it writes. So does the filter: `.meta` is a shallow
copy of the wrapped dataset's metadata whose `stats` are lerobot's per-episode stats (`get_feature_stats`) of
every kept prefix, one per copy, folded as lerobot's `aggregate_stats` folds them (`fast_stats.StatsFold`,
bit-identical) in episode order -- what `curate` writes for the same table, so the two routes train with the
same normalization. Image and video features keep the wrapped dataset's stats (recomputing them would decode
every kept frame; lerobot-train's `use_imagenet_stats` replaces them anyway). `stats="source"` keeps the wrapped
dataset's stats and its `meta` object unchanged.

The truncation table (written by `lerobot-fork curate`, parquet or JSON records) has one row per source episode;
`load_truncation_table` reads and validates it. A table that does not cover every episode of the wrapped dataset
is an error naming the missing episodes, unless `missing="keep"` (keep them whole) or `missing="drop"`.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from lerobot.datasets.compute_stats import get_feature_stats
from lerobot.datasets.sampler import EpisodeAwareSampler

from lerobot_fork.datasets.episode_reader import episodes_column
from lerobot_fork.datasets.fast_stats import StatsFold
from lerobot_fork.errors import ForkError

REQUIRED_COLUMNS = ("episode_index", "pair_id", "role", "tau_s", "tau_f", "keep_len", "multiplicity", "score_max",
                    "score_median", "fallback", "rule", "config_hash")
ROLES = ("success", "failure", "unpaired")
MISSING_POLICIES = ("error", "keep", "drop")
STATS_POLICIES = ("kept", "source")
_NO_STATS_DTYPES = ("image", "video", "string", "language")


# ---------------------------------------------------------------------------------------------------------------
# The truncation table
# ---------------------------------------------------------------------------------------------------------------

def load_truncation_table(path: str | Path) -> pd.DataFrame:
    """Read a truncation table from `.parquet` or `.json` (a list of records, nulls as null) and validate it
    (`validate_truncation_table`). Errors name the file and the column."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".json"):
        raise ForkError("a truncation table must be a .parquet or .json file", file=path)
    if not path.is_file():
        raise ForkError("no such truncation table", file=path)
    try:
        if suffix == ".parquet":
            frame = pd.read_parquet(path)
        else:
            records = json.loads(path.read_text())
            if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
                raise ForkError("a JSON truncation table must be a list of row objects", file=path)
            frame = pd.DataFrame.from_records(records)
    except ForkError:
        raise
    except Exception as err:  # unreadable parquet, malformed JSON
        raise ForkError(f"cannot read the truncation table: {err}", file=path) from err
    return validate_truncation_table(frame, file=path)


def validate_truncation_table(frame: pd.DataFrame, *, file=None) -> pd.DataFrame:
    """Check columns and types and return a copy with canonical dtypes: `episode_index`, `keep_len`,
    `multiplicity` int64 (non-null, >= 0, episode indices unique); `pair_id`, `tau_s`, `tau_f` Int64 (nullable);
    `score_max`, `score_median` float64; `fallback` boolean (nullable); `role` one of success / failure /
    unpaired; `rule`, `config_hash` str. Other columns (`split`, `length`, ...) pass through.

    >>> rows = [dict(episode_index=0, pair_id=0, role="success", tau_s=5, tau_f=None, keep_len=40, multiplicity=1,
    ...              score_max=None, score_median=None, fallback=False, rule="cop_prefix", config_hash="ab12"),
    ...         dict(episode_index=1, pair_id=0, role="failure", tau_s=5, tau_f=7.0, keep_len=7, multiplicity=2,
    ...              score_max=3.5, score_median=1.0, fallback=True, rule="cop_prefix", config_hash="ab12")]
    >>> table = validate_truncation_table(pd.DataFrame(rows))
    >>> table["tau_f"].tolist(), table["keep_len"].dtype.name, table["fallback"].dtype.name
    ([<NA>, 7], 'int64', 'boolean')
    >>> validate_truncation_table(pd.DataFrame(rows).drop(columns="keep_len"), file="t.json")
    Traceback (most recent call last):
    ...
    lerobot_fork.errors.ForkError: file t.json, key keep_len: the truncation table has no column 'keep_len'
    """
    if not isinstance(frame, pd.DataFrame):
        raise ForkError(f"a truncation table must be a pandas DataFrame, got {type(frame).__name__}", file=file)
    for column in REQUIRED_COLUMNS:
        if column not in frame.columns:
            raise ForkError(f"the truncation table has no column {column!r}", file=file, key=column)
    out = frame.reset_index(drop=True).copy()
    for column in ("episode_index", "keep_len", "multiplicity"):
        out[column] = _integer_column(out[column], column, file, nullable=False).astype("int64")
        negative = out.index[out[column] < 0]
        if len(negative):
            row = int(negative[0])
            raise ForkError(f"must be >= 0, row {row} has {int(out[column][row])}", file=file,
                            episode=int(out["episode_index"][row]) if column != "episode_index" else None,
                            key=column)
    duplicated = out["episode_index"][out["episode_index"].duplicated()]
    if len(duplicated):
        raise ForkError(f"episodes listed more than once: {sorted(set(duplicated.tolist()))[:10]}", file=file,
                        key="episode_index")
    for column in ("pair_id", "tau_s", "tau_f"):
        out[column] = _integer_column(out[column], column, file, nullable=True)
    for column in ("score_max", "score_median"):
        values = pd.to_numeric(out[column], errors="coerce")
        bad = values.isna() & out[column].notna()
        if bad.any() or out[column].map(lambda v: isinstance(v, bool)).any():
            raise ForkError(f"must be a number or null, row {int(np.flatnonzero(bad)[0]) if bad.any() else 0} "
                            "is not", file=file, key=column)
        out[column] = values.astype("float64")
    out["fallback"] = _boolean_column(out["fallback"], file)
    bad_role = ~out["role"].isin(ROLES)
    if bad_role.any():
        row = int(np.flatnonzero(bad_role)[0])
        raise ForkError(f"must be one of {ROLES}, row {row} has {out['role'][row]!r}", file=file,
                        episode=int(out["episode_index"][row]), key="role")
    for column in ("rule", "config_hash"):
        bad = ~out[column].map(lambda v: isinstance(v, str))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ForkError(f"must be a string, row {row} has {out[column][row]!r}", file=file,
                            episode=int(out["episode_index"][row]), key=column)
        out[column] = out[column].astype(object)
    return out


def _integer_column(values: pd.Series, column: str, file, *, nullable: bool) -> pd.Series:
    """Whole numbers (ints, or floats without a fractional part as JSON/pandas give them) -> Int64."""
    present = values.notna()
    if not nullable and not present.all():
        raise ForkError(f"must not be null, row {int(np.flatnonzero(~present)[0])} is", file=file, key=column)
    if values.map(lambda v: isinstance(v, (bool, np.bool_))).any():
        raise ForkError("must hold integers, not booleans", file=file, key=column)
    numbers = pd.to_numeric(values, errors="coerce")
    bad = present & (numbers.isna() | ~np.isfinite(numbers.astype("float64")) |
                     (numbers.astype("float64") % 1 != 0))
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ForkError(f"must hold integers{' or null' if nullable else ''}, row {row} has {values[row]!r}",
                        file=file, key=column)
    return numbers.astype("Int64")


def _boolean_column(values: pd.Series, file) -> pd.Series:
    ok = values.map(lambda v: v is None or v is pd.NA or isinstance(v, (bool, np.bool_)) or
                    (isinstance(v, float) and np.isnan(v)))
    if not ok.all():
        row = int(np.flatnonzero(~ok)[0])
        raise ForkError(f"must be true, false or null, row {row} has {values[row]!r}", file=file, key="fallback")
    return values.astype("boolean")


# ---------------------------------------------------------------------------------------------------------------
# The filtered view
# ---------------------------------------------------------------------------------------------------------------

class FilteredDataset(torch.utils.data.Dataset):
    """The frames of `dataset` that `table` keeps, as a map-style torch Dataset; see the module doc.

    Args:
        dataset: a map-style `LeRobotDataset` (optionally episode-filtered, with `delta_timestamps`).
        table: a truncation table (DataFrame) or the path of one (.parquet / .json).
        missing: what to do with the wrapped dataset's episodes the table does not list: "error" (raise, naming
            them), "keep" (keep them whole, once) or "drop".
        stats: "kept" (recompute numeric stats over the kept frames, as the curated route does) or "source".

    Attributes:
        meta: the wrapped dataset's metadata (a shallow copy with recomputed `stats` when stats="kept").
        num_frames: items, counting copies (= len).
        num_episodes: kept episode copies (an episode with multiplicity 2 counts twice).
        episodes: the kept source episode indices, sorted.
        episode_ranges: {source episode: (start, end)} of its kept frames in the wrapped dataset's own index
            space (what `dataset[i]` takes).
        item_ranges: [(start, end)] of each episode copy in this dataset's index space, in order.
    """

    def __init__(self, dataset, table: pd.DataFrame | str | Path, *, missing: str = "error", stats: str = "kept"):
        if missing not in MISSING_POLICIES:
            raise ForkError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}")
        if stats not in STATS_POLICIES:
            raise ForkError(f"stats must be one of {STATS_POLICIES}, got {stats!r}")
        if isinstance(dataset, torch.utils.data.IterableDataset) or not hasattr(dataset, "meta"):
            raise ForkError(f"FilteredDataset wraps a map-style LeRobotDataset, got {type(dataset).__name__}")
        table_file = None
        if isinstance(table, (str, Path)):
            table_file = Path(table)
            table = load_truncation_table(table_file)
        else:
            table = validate_truncation_table(table)
        self._dataset = dataset
        self._table = table
        self._table_name = table_file if table_file is not None else "truncation table"
        self._plan(missing)
        self._delta = {key: np.asarray(deltas, dtype=np.int64) for key, deltas in
                       (getattr(getattr(dataset, "reader", None), "delta_indices", None) or {}).items()}
        self._visual = set(dataset.meta.camera_keys)
        self.meta = dataset.meta if stats == "source" else self._meta_with_kept_stats()

    # -- construction ---------------------------------------------------------------------------------------------

    def _plan(self, missing: str) -> None:
        meta = self._dataset.meta
        total = meta.total_episodes
        selected = list(self._dataset.episodes) if self._dataset.episodes is not None else list(range(total))
        rows = self._table.set_index("episode_index")
        foreign = sorted(int(e) for e in rows.index if e >= total)
        if foreign:
            raise ForkError(f"the table lists episodes the dataset ({total} episodes) does not have: {foreign[:10]}",
                            file=self._table_name, key="episode_index")
        absent = [e for e in selected if e not in rows.index]
        if absent and missing == "error":
            raise ForkError(f"the table does not cover {len(absent)} episode(s) of the dataset: {absent[:20]}"
                            f"{' ...' if len(absent) > 20 else ''}; pass missing='keep' or missing='drop'",
                            file=self._table_name, key="episode_index")
        ep_from = episodes_column(meta.episodes, "dataset_from_index", np.int64)
        ep_to = episodes_column(meta.episodes, "dataset_to_index", np.int64)
        a2r = self._dataset.absolute_to_relative_idx
        episodes, starts, keeps, fulls, copies = [], [], [], [], []
        for ep in selected:
            length = int(ep_to[ep] - ep_from[ep])
            if ep in rows.index:
                row = rows.loc[ep]
                keep, mult = int(row["keep_len"]), int(row["multiplicity"])
                if keep > length:
                    raise ForkError(f"keep_len {keep} exceeds the episode's {length} frames", file=self._table_name,
                                    episode=int(ep), key="keep_len")
                if "length" in rows.columns and pd.notna(row["length"]) and int(row["length"]) != length:
                    raise ForkError(f"the table says the episode has {int(row['length'])} frames, the dataset has "
                                    f"{length}: is it the table of another dataset?", file=self._table_name,
                                    episode=int(ep), key="length")
            else:
                keep, mult = (length, 1) if missing == "keep" else (0, 0)
            if keep == 0 or mult == 0:
                continue
            episodes.append(int(ep))
            starts.append(int(ep_from[ep]))
            keeps.append(keep)
            fulls.append(length)
            copies.append(mult)
        if not episodes:
            raise ForkError("the table keeps no frame of the dataset", file=self._table_name, key="keep_len")
        self._ep = np.asarray(episodes, dtype=np.int64)  # [E] kept source episodes
        self._ep_start = np.asarray(starts, dtype=np.int64)  # [E] absolute index of each episode's first frame
        self._ep_keep = np.asarray(keeps, dtype=np.int64)  # [E] kept frames
        self._ep_full = np.asarray(fulls, dtype=np.int64)  # [E] frames in the source episode
        self._ep_copies = np.asarray(copies, dtype=np.int64)  # [E] multiplicity
        self._copy_ep = np.repeat(np.arange(len(episodes)), self._ep_copies)  # [C] kept-episode row of each copy
        self._offsets = np.concatenate([[0], np.cumsum(self._ep_keep[self._copy_ep])])  # [C + 1]
        self._a2r = a2r

    def _meta_with_kept_stats(self):
        meta = self._dataset.meta
        keys = [k for k, ft in meta.features.items() if ft["dtype"] not in _NO_STATS_DTYPES]
        columns = self._dataset.hf_dataset.with_format("numpy", columns=keys)
        folded = StatsFold()  # lerobot's aggregate_stats fold, bit-identical (datasets.fast_stats)
        for row in range(len(self._ep)):
            first = self._relative(int(self._ep_start[row]))
            last = self._relative(int(self._ep_start[row] + self._ep_keep[row] - 1))
            if last - first != self._ep_keep[row] - 1:
                raise ForkError("the episode's frames are not contiguous in the wrapped dataset",
                                episode=int(self._ep[row]))
            frames = columns[first:last + 1]
            episode_stats = {}
            for key in keys:
                values = np.asarray(frames[key])  # [T] or [T, D]
                episode_stats[key] = get_feature_stats(values, axis=0, keepdims=values.ndim == 1)
            for _ in range(int(self._ep_copies[row])):  # one fold per copy, as lerobot's writer folds episodes
                folded.add(episode_stats)
        view = copy.copy(meta)
        view.stats = {**{key: dict(value) for key, value in (meta.stats or {}).items()}, **(folded.result() or {})}
        return view

    # -- the torch Dataset ---------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return int(self._offsets[-1])

    def __getitem__(self, k: int) -> dict:
        row, index = self._absolute(k)
        return self._cut(self._dataset[self._relative(index)], row, index)

    def __getitems__(self, ks) -> list[dict]:
        """A batch (torch's batched-fetch protocol): through the wrapped dataset's own `__getitems__` where it
        has one (`lerobot_fork.datasets.batched_items`), then cut as `__getitem__` cuts each item."""
        located = [self._absolute(k) for k in ks]
        relative = [self._relative(index) for _, index in located]
        batched = getattr(self._dataset, "__getitems__", None)
        items = batched(relative) if batched is not None else [self._dataset[i] for i in relative]
        return [self._cut(item, row, index) for item, (row, index) in zip(items, located, strict=True)]

    def _absolute(self, k: int) -> tuple[int, int]:
        """Item k -> (kept-episode row, absolute index of its frame)."""
        row, position = self._locate(k)
        return row, int(self._ep_start[row]) + position

    def _cut(self, item: dict, row: int, index: int) -> dict:
        """lerobot's item at absolute frame `index`, with windows past the episode's new end padded."""
        start, keep = int(self._ep_start[row]), int(self._ep_keep[row])
        if keep == self._ep_full[row] or not self._delta:
            return item  # lerobot already pads at this (real) end
        end = start + keep  # the new end, exclusive
        for key, deltas in self._delta.items():
            over = index + deltas >= end  # [n] queries past the new end
            if not over.any():
                continue
            values = item[key].clone()  # [n, ...]
            values[torch.from_numpy(over)] = self._last_kept_value(item, key, deltas, index, start, end)
            item[key] = values
            item[f"{key}_is_pad"] = item[f"{key}_is_pad"] | torch.from_numpy(over)
        return item

    def _locate(self, k: int) -> tuple[int, int]:
        """Item k -> (kept-episode row, position in the episode)."""
        n = len(self)
        if not -n <= k < n:
            raise IndexError(f"index {k} out of range for a FilteredDataset of {n} frames")
        k = int(k) % n
        copy_ = int(np.searchsorted(self._offsets, k, side="right")) - 1
        return int(self._copy_ep[copy_]), k - int(self._offsets[copy_])

    def _relative(self, absolute: int) -> int:
        return absolute if self._a2r is None else self._a2r[absolute]

    def _last_kept_value(self, item: dict, key: str, deltas: np.ndarray, index: int, start: int, end: int):
        """lerobot's value of `key` at frame end - 1 (the last kept frame), as the item's own query gives it where
        one of its offsets lands there (always, for contiguous chunks); else from another kept frame's item
        (visual keys: decoded and transformed by lerobot) or the raw row (other keys)."""
        hit = np.flatnonzero(index + deltas == end - 1)
        if hit.size:
            return item[key][int(hit[0])]
        usable = np.flatnonzero((deltas >= 0) & (deltas <= end - 1 - start))
        if usable.size:
            q = int(usable[0])
            return self._dataset[self._relative(end - 1 - int(deltas[q]))][key][q]
        if key not in self._visual:
            return self._dataset.hf_dataset[self._relative(end - 1)][key]
        raise ForkError(f"cannot pad {key!r} at the new episode end: none of its delta offsets {deltas.tolist()} "
                        "reaches the last kept frame from a kept frame", key=key)

    # -- what lerobot-train and users read ------------------------------------------------------------------------

    @property
    def dataset(self):
        """The wrapped LeRobotDataset."""
        return self._dataset

    @property
    def table(self) -> pd.DataFrame:
        """The validated truncation table."""
        return self._table

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def num_episodes(self) -> int:
        return int(self._ep_copies.sum())

    @property
    def episodes(self) -> list[int]:
        return self._ep.tolist()

    @property
    def fps(self) -> int:
        return self.meta.fps

    @property
    def features(self) -> dict:
        return self.meta.features

    @property
    def absolute_to_relative_idx(self) -> None:
        """None: this view's indices are its own (0 .. len - 1); `FilteredEpisodeSampler` yields them."""
        return None

    @property
    def episode_ranges(self) -> dict[int, tuple[int, int]]:
        out = {}
        for ep, start, keep in zip(self._ep, self._ep_start, self._ep_keep, strict=True):
            first = self._relative(int(start))
            out[int(ep)] = (first, first + int(keep))
        return out

    @property
    def item_ranges(self) -> list[tuple[int, int]]:
        return [(int(a), int(b)) for a, b in zip(self._offsets[:-1], self._offsets[1:], strict=True)]

    def source_index(self, k: int) -> int:
        """The wrapped dataset's index (what `dataset[i]` takes) of item k."""
        row, position = self._locate(k)
        return self._relative(int(self._ep_start[row]) + position)

    def source_indices(self) -> np.ndarray:
        """[num_frames] the wrapped dataset's index of every item, in order."""
        return np.asarray([self.source_index(k) for k in range(len(self))], dtype=np.int64)

    def __repr__(self) -> str:
        return (f"FilteredDataset(repo_id={self.meta.repo_id!r}, frames={self.num_frames} of "
                f"{self._dataset.num_frames}, episode copies={self.num_episodes} from {len(self._ep)} of "
                f"{self._dataset.num_episodes} episodes)")


# ---------------------------------------------------------------------------------------------------------------
# The sampler
# ---------------------------------------------------------------------------------------------------------------

class FilteredEpisodeSampler(EpisodeAwareSampler):
    """lerobot's `EpisodeAwareSampler` over a `FilteredDataset`: every episode copy ends at its new end, so
    `drop_n_last_frames` counts back from `keep_len`, not from the source episode's end. Shuffling draws one
    permutation per epoch from a generator seeded by (seed, epoch), so runs reproduce and `state_dict` /
    `load_state_dict` resume as in lerobot-train. Yields indices of the FilteredDataset."""

    def __init__(self, dataset: FilteredDataset, *, drop_n_first_frames: int = 0, drop_n_last_frames: int = 0,
                 shuffle: bool = False, seed: int = 0):
        if not isinstance(dataset, FilteredDataset):
            raise ForkError(f"FilteredEpisodeSampler samples a FilteredDataset, got {type(dataset).__name__}")
        ranges = np.asarray(dataset.item_ranges, dtype=np.int64)  # [C, 2]
        try:
            super().__init__(ranges[:, 0].tolist(), ranges[:, 1].tolist(), drop_n_first_frames=drop_n_first_frames,
                             drop_n_last_frames=drop_n_last_frames, shuffle=shuffle, seed=seed)
        except ValueError as err:
            raise ForkError(str(err), key="drop_n_last_frames") from err


def describe(dataset: FilteredDataset) -> Mapping[str, int]:
    """Counts for logs: source and kept frames and episodes."""
    return {"source_frames": int(dataset.dataset.num_frames), "kept_frames": dataset.num_frames,
            "source_episodes": int(dataset.dataset.num_episodes), "kept_episodes": len(dataset.episodes),
            "episode_copies": dataset.num_episodes}
