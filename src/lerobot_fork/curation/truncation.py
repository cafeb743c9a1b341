"""The truncation table: one row per source episode, saying how much of it a rule keeps and why."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

COLUMNS = ["episode_index", "pair_id", "role", "split", "length", "tau_s", "tau_f", "fork_time", "keep_len",
           "multiplicity", "score_max", "score_median", "fallback", "true_fork", "command_fork", "failure_mode",
           "init_distance", "rule", "config_hash"]
TABLE_NAME = "lerobot_fork_truncation"


def keep_plan(records, lengths, pairs, mined, curation, held_out, rule) -> dict:
    """{episode: (split, keep, multiplicity)} for every source episode. pairs: [(pid, s, f, dist)]; mined: pair
    ids of train pairs with a fork; curation: {episode: (keep, multiplicity)} the rule gave the mined pairs;
    held_out: pair ids left out of this split. Unpaired episodes and pairs the miner skipped: successes stay
    whole, failures are kept whole only by bc_all."""
    pair_of = episode_pairs(pairs)
    plan = {}
    for rec in records:
        ep = rec["episode_index"]
        pids = pair_of.get(ep, [])
        if pids and all(pid in held_out for pid in pids):
            plan[ep] = ("held_out", 0, 0)
        elif any(pid in mined for pid in pids):
            plan[ep] = ("train", *curation[ep])
        else:
            whole = rec["role"] == "success" or rule == "bc_all"
            plan[ep] = ("unpaired" if not pids else "skipped", *((int(lengths[ep]), 1) if whole else (0, 0)))
    return plan


def episode_pairs(pairs) -> dict:
    """{episode: [pair ids]}: one pair per episode, except a success that nearest pairing gave several failures."""
    out: dict = {}
    for pid, s, f, _ in pairs:
        for ep in (s, f):
            out.setdefault(ep, []).append(pid)
    return out


def truncation_rows(records, lengths, pairs, forks, curation, held_out, skipped, *, rule, config_hash):
    """Rows for every episode (see keep_plan); forks: {pid: PairFork} of the mined train pairs; skipped:
    {pid: reason}."""
    plan = keep_plan(records, lengths, pairs, set(forks), curation, held_out, rule)
    by_episode, pair_of = {}, episode_pairs(pairs)
    for pid, s, f, dist in pairs:  # a success in several pairs: its first one
        for ep, role in ((s, "success"), (f, "failure")):
            by_episode.setdefault(ep, (pid, role, dist))
    shared = any(len(p) > 1 for p in pair_of.values())
    rows = []
    for rec in records:
        ep = rec["episode_index"]
        pid, role, dist = by_episode.get(ep, (None, "unpaired", None))
        fork = forks.get(pid)
        split, keep, mult = plan[ep]
        rows.append({
            "episode_index": int(ep), "pair_id": None if pid is None else int(pid), "role": role, "split": split,
            "length": int(lengths[ep]),
            "tau_s": None if fork is None else int(fork.tau_s), "tau_f": None if fork is None else int(fork.tau_f),
            "fork_time": None if fork is None else float(fork.tau_f / fork.tf),
            "keep_len": int(keep), "multiplicity": int(mult),
            "score_max": None if fork is None else float(fork.score_max),
            "score_median": None if fork is None else float(fork.score_median),
            "fallback": None if fork is None else bool(fork.fallback),
            "true_fork": rec.get("true_fork"), "command_fork": rec.get("command_fork"),
            "failure_mode": rec.get("failure_mode"),
            "init_distance": None if dist is None else float(dist),
            "rule": rule, "config_hash": config_hash,
            **({"skip_reason": skipped[pid]} if pid in skipped else {}),
            **({"pair_ids": ",".join(str(p) for p in pair_of.get(ep, []))} if shared else {}),
        })
    return rows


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
