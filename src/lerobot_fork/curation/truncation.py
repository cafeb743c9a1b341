"""The truncation table: one row per source episode, saying how much of it a rule keeps and why."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_fork.curation.pairs import PairColumns
from lerobot_fork.curation.records import TRUTH_KEYS

COLUMNS = ["episode_index", "pair_id", "role", "split", "length", "tau_s", "tau_f", "fork_time", "keep_len",
           "multiplicity", "score_max", "score_median", "fallback", "true_fork", "command_fork", "failure_mode",
           "init_distance", "rule", "config_hash"]
TABLE_NAME = "lerobot_fork_truncation"


def keep_plan(records, lengths, pairs, mined, curation, held_out, rule) -> tuple:
    """(split [E] object, keep [E] int64, multiplicity [E] int64) of every source episode 0..E-1 (`records`, an
    EpisodeRecords, in episode order). pairs: PairColumns or [(pid, s, f, dist)]; mined: pair ids of train pairs with a fork;
    curation: the rule's Curation of the mined pairs (None when there are none); held_out: pair ids left out of
    this split (pair ids: arrays, sets or other iterables). Unpaired episodes and pairs the miner skipped: successes
    stay whole, failures are kept whole only by bc_all."""
    n = len(records)
    lengths = np.asarray(lengths, np.int64)[:n]
    pairs = PairColumns.of(pairs)
    pid, s, f = pairs.pair_id, pairs.success, pairs.failure
    ends = np.concatenate([s, f])
    count = np.bincount(ends, minlength=n)  # [E] pairs of each episode
    in_mined = np.tile(np.isin(pid, _id_array(mined)), 2).astype(np.int64)
    in_held = np.tile(np.isin(pid, _id_array(held_out)), 2).astype(np.int64)
    n_mined = np.bincount(ends, weights=in_mined, minlength=n)
    n_held = np.bincount(ends, weights=in_held, minlength=n)
    held, train = (count > 0) & (n_held == count), (count > 0) & (n_held < count) & (n_mined > 0)
    rest = ~held & ~train
    whole = rest & (records.success | (rule == "bc_all"))
    keep, mult = np.where(whole, lengths, 0), whole.astype(np.int64)
    if train.any():
        cur_keep, cur_mult = np.zeros(n, np.int64), np.zeros(n, np.int64)
        episodes = np.asarray(curation.episodes, np.int64)
        eps, last = np.unique(episodes[::-1], return_index=True)  # an episode listed twice: its last entry
        last = len(episodes) - 1 - last
        cur_keep[eps], cur_mult[eps] = np.asarray(curation.keep)[last], np.asarray(curation.multiplicity)[last]
        keep, mult = np.where(train, cur_keep, keep), np.where(train, cur_mult, mult)
    split = _labels(np.where(held, 0, np.where(train, 1, np.where(count == 0, 2, 3))),
                    ("held_out", "train", "unpaired", "skipped"))
    return split, keep.astype(np.int64), mult.astype(np.int64)


def truncation_table(records, lengths, pairs, forks, curation, held_out, skipped, *, rule, config_hash):
    """The truncation table (COLUMNS, then skip_reason where a pair was skipped and pair_ids where a success is in
    several pairs), one row per source episode 0..E-1 in order (see keep_plan); forks: the ForkTable (or
    {pid: ForkSummary}) of the mined train pairs; skipped: {pid: reason}. Built as columns: a dict per row costs
    0.5 KB an episode."""
    from lerobot_fork.core.forks import ForkTable

    n = len(records)
    forks, pairs = ForkTable.of(forks), PairColumns.of(pairs)
    split, keep, mult = keep_plan(records, lengths, pairs, forks.pair_id, curation, held_out, rule)
    pid, s, f = pairs.pair_id, pairs.success, pairs.failure
    n_pairs = len(pid)
    first = np.full(n, -1, np.int64)  # [E] the episode's first pair (a success in several pairs: its first one)
    for ends in (f, s):
        eps, at = np.unique(ends, return_index=True)
        first[eps] = at
    paired = first >= 0
    at = np.where(paired, first, n_pairs)  # per-pair columns below have a last row for the unpaired
    pid = np.append(pid, 0)
    dist = np.append(pairs.distance, np.nan)
    has_fork, fallback = np.zeros(n_pairs + 1, bool), np.zeros(n_pairs + 1, bool)
    fork_values = np.ones((n_pairs + 1, 5), np.float64)  # tau_s, tau_f, tf, score_max, score_median
    row = forks.rows(pid[:n_pairs])  # [P] the pair's row in forks, -1: not mined
    mined_pairs = np.flatnonzero(row >= 0)
    row = row[mined_pairs]
    has_fork[mined_pairs], fallback[mined_pairs] = True, forks.fallback[row]
    fork_values[mined_pairs] = np.stack([forks.tau_s[row], forks.tau_f[row], forks.tf[row], forks.score_max[row],
                                         forks.score_median[row]], axis=1)
    mined = paired & has_fork[at]
    values = fork_values[at]
    role = _labels(np.where(~paired, 0, np.where(records.success, 1, 2)), ("unpaired", "success", "failure"))
    columns = {
        "episode_index": records.episode.copy(), "pair_id": _ints(pid[at], paired), "role": role, "split": split,
        "length": np.asarray(lengths, np.int64)[:n].copy(),
        "tau_s": _ints(values[:, 0], mined), "tau_f": _ints(values[:, 1], mined),
        "fork_time": _floats(values[:, 1] / values[:, 2], mined),
        "keep_len": keep, "multiplicity": mult,
        "score_max": _floats(values[:, 3], mined), "score_median": _floats(values[:, 4], mined),
        "fallback": pd.arrays.BooleanArray(fallback[at] & mined, ~mined),
        **{key: _truth(records.truth(key), key) for key in TRUTH_KEYS},
        "init_distance": _floats(dist[at], ~np.isnan(dist[at])),
        "rule": _labels(np.zeros(n, np.int64), (rule,)), "config_hash": _labels(np.zeros(n, np.int64), (config_hash,)),
    }
    extra = {}
    skip = np.array([p in skipped for p in np.where(paired, pid[at], -1).tolist()], bool) if skipped else None
    if skip is not None and skip.any():
        reason = np.full(n, np.nan, dtype=object)
        for e in np.flatnonzero(skip).tolist():
            reason[e] = skipped[int(pid[at[e]])]
        extra["skip_reason"] = reason
    if len(s) != len(np.unique(s)):  # nearest pairing gave a success several failures: every pair of each
        of: dict = {}
        for pair_id, a, b in zip(pid[:n_pairs].tolist(), s.tolist(), f.tolist()):
            for ep in (a, b):
                of.setdefault(ep, []).append(str(pair_id))
        extra["pair_ids"] = np.array([",".join(of.get(e, [])) for e in range(n)], dtype=object)
        if "skip_reason" in extra and not skip[0]:  # a frame of row dicts orders its columns as they first appear
            extra = {"pair_ids": extra["pair_ids"], "skip_reason": extra["skip_reason"]}
    return pd.DataFrame({**columns, **extra})


def _id_array(ids) -> np.ndarray:
    """[n] int64 of pair ids given as an array, a set or another iterable."""
    if isinstance(ids, np.ndarray):
        return ids.astype(np.int64, copy=False)
    return np.fromiter(ids, np.int64)


def _labels(codes: np.ndarray, names: tuple) -> np.ndarray:
    """[E] object array of names[code]: E references to len(names) strings (np.where on strings and np.full
    make a string object per row, 50 B each)."""
    table = np.empty(len(names), dtype=object)
    table[:] = names
    return table[codes]


def _ints(values: np.ndarray, present: np.ndarray) -> pd.arrays.IntegerArray:
    return pd.arrays.IntegerArray(np.where(present, values, 0).astype(np.int64), ~present)


def _floats(values: np.ndarray, present: np.ndarray):
    """float64 with NaN where absent, or an object column of None when none is present (as pandas makes of a
    column of Nones)."""
    if not present.any():
        return np.full(len(present), None, dtype=object)
    return np.where(present, values, np.nan).astype(np.float64)


def _truth(values: list, key: str):
    """The sidecar's ground-truth column as the table holds it: Int64 forks, failure modes as objects."""
    if key == "failure_mode":
        return pd.Series(values, dtype=object).to_numpy()
    return pd.array(values, dtype="Int64")


def to_frame(rows) -> pd.DataFrame:
    frame = pd.DataFrame(rows)
    for col in COLUMNS:
        if col not in frame:
            frame[col] = None
    extra = [c for c in frame.columns if c not in COLUMNS]
    frame = frame[COLUMNS + extra]
    for col in ("pair_id", "tau_s", "tau_f", "true_fork", "command_fork"):
        frame[col] = frame[col].astype("Int64")
    frame["fallback"] = frame["fallback"].astype("boolean")
    return frame


def write_table(frame: pd.DataFrame, folder: Path, name: str = TABLE_NAME) -> tuple[Path, Path]:
    """Write `name`.parquet and `name`.json (records, nulls as null) into `folder`, each atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    pq_path, js_path = folder / f"{name}.parquet", folder / f"{name}.json"
    tmp = folder / f".{name}.parquet.partial"
    frame.to_parquet(tmp, index=False)
    os.replace(tmp, pq_path)
    tmp = folder / f".{name}.json.partial"
    with tmp.open("w") as f:
        write_json_records(frame, f)
    os.replace(tmp, js_path)
    return pq_path, js_path


def write_json_records(frame: pd.DataFrame, f, chunk: int = 10_000) -> None:
    """`json.dumps(json.loads(frame.to_json(orient="records")), indent=1)` into the text file `f`, byte for byte,
    converting `chunk` rows at a time: the whole at once holds a dict per row and every piece of the encoded text
    (823 MB at 200,000 episodes, against 11 MB)."""
    sep = "[\n "
    for start in range(0, len(frame), chunk):
        for record in json.loads(frame.iloc[start:start + chunk].to_json(orient="records")):
            f.write(sep + json.dumps(record, indent=1).replace("\n", "\n "))  # one level deeper, as in the list
            sep = ",\n "
    f.write("[]" if sep == "[\n " else "\n]")


def truth_column(fail) -> str:
    """The recorded fork that mined forks are compared with: command_fork where every labelled failure has one
    (generator version 2), else true_fork (docs/fork_accuracy.md, "Which fork is true")."""
    labelled = fail[fail["true_fork"].notna() & (fail["true_fork"] >= 0)]
    if len(labelled) and labelled["command_fork"].notna().all():
        return "command_fork"
    return "true_fork"
