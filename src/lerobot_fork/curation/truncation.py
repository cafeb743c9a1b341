"""The truncation table: one row per source episode, saying how much of it a rule keeps and why."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

COLUMNS = ["episode_index", "pair_id", "role", "split", "length", "tau_s", "tau_f", "fork_time", "keep_len",
           "multiplicity", "score_max", "score_median", "fallback", "true_fork", "failure_mode", "init_distance",
           "rule", "config_hash"]
TABLE_NAME = "lerobot_fork_truncation"


def truncation_rows(records, lengths, pairs, forks, curation, held_out, skipped, *, rule, config_hash):
    """Rows for every episode. records: sidecar episode records; lengths: [E]; pairs: [(pid, s, f, dist)];
    forks: {pid: PairFork}; curation: {episode: (keep, multiplicity)} for the train pairs; held_out: pair ids
    dropped from this split; skipped: {pid: reason}; unpaired successes stay whole, unpaired failures are kept
    whole only by bc_all."""
    by_episode = {}
    for pid, s, f, dist in pairs:
        for ep, role in ((s, "success"), (f, "failure")):
            by_episode[ep] = (pid, role, dist)
    rows = []
    for rec in records:
        ep = rec["episode_index"]
        pid, role, dist = by_episode.get(ep, (None, "unpaired", None))
        fork = forks.get(pid)
        if pid is not None and pid in held_out:
            split, keep, mult = "held_out", 0, 0
        elif fork is not None:
            split = "train"
            keep, mult = curation[ep]
        else:  # unpaired, or a pair the miner skipped
            split = "unpaired" if pid is None else "skipped"
            whole = rec["role"] == "success" or rule == "bc_all"
            keep, mult = (int(lengths[ep]), 1) if whole else (0, 0)
        rows.append({
            "episode_index": int(ep), "pair_id": None if pid is None else int(pid), "role": role, "split": split,
            "length": int(lengths[ep]),
            "tau_s": None if fork is None else int(fork.tau_s), "tau_f": None if fork is None else int(fork.tau_f),
            "fork_time": None if fork is None else float(fork.tau_f / fork.tf),
            "keep_len": int(keep), "multiplicity": int(mult),
            "score_max": None if fork is None else float(fork.score.max()),
            "score_median": None if fork is None else float(np.median(fork.score)),
            "fallback": None if fork is None else bool(fork.fallback),
            "true_fork": rec.get("true_fork"), "failure_mode": rec.get("failure_mode"),
            "init_distance": None if dist is None else float(dist),
            "rule": rule, "config_hash": config_hash,
            **({"skip_reason": skipped[pid]} if pid in skipped else {}),
        })
    return rows


def to_frame(rows) -> pd.DataFrame:
    frame = pd.DataFrame(rows)
    for col in COLUMNS:
        if col not in frame:
            frame[col] = None
    extra = [c for c in frame.columns if c not in COLUMNS]
    frame = frame[COLUMNS + extra]
    for col in ("pair_id", "tau_s", "tau_f", "true_fork"):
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
    records = json.loads(frame.to_json(orient="records"))
    tmp = folder / f".{name}.json.partial"
    tmp.write_text(json.dumps(records, indent=1))
    os.replace(tmp, js_path)
    return pq_path, js_path
