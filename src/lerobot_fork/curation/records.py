"""What curate knows of each source episode before mining, as columns: outcome, stored pair id, initial state,
and the sidecar's ground truth where there is one.

A record per episode as a dict costs about 0.6 KB (the dict, its boxed ints, the array view) and pins the
allocator's pages it lies in: 120 MB at 200,000 episodes, held from the labels to the truncation table. The
columns cost what their values do (8 B a value, 8 D for the initial state)."""

from __future__ import annotations

import numpy as np

TRUTH_KEYS = ("true_fork", "command_fork", "failure_mode")  # the sidecar's ground truth, None without one


class EpisodeRecords:
    """Per episode k (episode index `episode[k]`): success [E] bool, pair_id [E] int64 (valid where has_pair_id),
    init_state [E, D] float64 (None when the episodes' initial states differ in size: `init_dims` lists the
    sizes), and `side`, the sidecar's episode records (None without a sidecar)."""

    __slots__ = ("episode", "has_pair_id", "init_dims", "init_state", "pair_id", "side", "success")

    def __init__(self, episode, success, pair_id, has_pair_id, init_state, init_dims, side=None):
        self.episode = np.asarray(episode, np.int64)
        self.success = np.asarray(success, bool)
        self.pair_id, self.has_pair_id = np.asarray(pair_id, np.int64), np.asarray(has_pair_id, bool)
        self.init_state, self.init_dims, self.side = init_state, tuple(init_dims), side

    @classmethod
    def of_labels(cls, labels, first_states: np.ndarray, sidecar: dict | None) -> EpisodeRecords:
        """Episodes 0..E-1 of `labels` (curation.labels). Pair ids: the labels', else the sidecar's where every
        episode has one. Initial state: the sidecar's (the simulator state) where there is one, else the first
        frame of the mined state columns (`first_states`, [E, D], row e episode e)."""
        episode = np.arange(len(labels.success), dtype=np.int64)
        success = np.asarray(labels.success, bool)
        side = None
        if sidecar is not None:
            by_episode = {r["episode_index"]: r for r in sidecar["episodes"]}
            side = [by_episode.get(e, {}) for e in episode.tolist()]
        pair_id = labels.pair_ids
        if pair_id is None and side and all(r.get("pair_id") is not None for r in side):
            pair_id = np.array([int(r["pair_id"]) for r in side], np.int64)
        has = np.full(len(episode), pair_id is not None)
        pair_id = np.zeros(len(episode), np.int64) if pair_id is None else np.asarray(pair_id, np.int64)
        if side is None:
            states = np.asarray(first_states, np.float64)
            return cls(episode, success, pair_id, has, states, (states.shape[1],), None)
        init = [np.asarray(r["init_state"], np.float64).reshape(-1) if r else np.asarray(first_states[e], np.float64)
                for r, e in zip(side, episode.tolist())]
        return cls(episode, success, pair_id, has, *_stack(init), side)

    @classmethod
    def of(cls, records) -> EpisodeRecords:
        """`records` itself, or the columns of a list of record dicts (a sidecar's: episode_index, role (else
        success), pair_id, init_state, and the ground truth)."""
        if isinstance(records, cls):
            return records
        records = list(records)
        has = np.array([r.get("pair_id") is not None for r in records], bool)
        success = [r["role"] == "success" if "role" in r else bool(r["success"]) for r in records]
        return cls([r["episode_index"] for r in records], success,
                   [r["pair_id"] if r.get("pair_id") is not None else 0 for r in records], has,
                   *_stack([np.asarray(r.get("init_state", ()), np.float64).reshape(-1) for r in records]), records)

    def __len__(self) -> int:
        return len(self.episode)

    def truth(self, key: str) -> list:
        """[E] the sidecar's `key` (TRUTH_KEYS) of each episode, None without a sidecar or where it has none."""
        if self.side is None:
            return [None] * len(self)
        return [r.get(key) for r in self.side]

    def __getitem__(self, k: int) -> dict:
        """Episode k's record as a dict: the sidecar's fields, then episode_index, success, role, pair_id,
        init_state and the ground truth."""
        rec = self.side[k] if self.side is not None else {}
        success = bool(self.success[k])
        return {**rec, "episode_index": int(self.episode[k]), "success": success,
                "role": "success" if success else "failure",
                "pair_id": int(self.pair_id[k]) if self.has_pair_id[k] else None,
                "init_state": None if self.init_state is None else self.init_state[k],
                **{key: rec.get(key) for key in TRUTH_KEYS}}


def _stack(states: list) -> tuple:
    """([E, D] array or None when the sizes differ, the sizes found)."""
    dims = sorted({len(s) for s in states})
    if len(dims) != 1:
        return None, dims
    return (np.stack(states) if states else np.zeros((0, dims[0] if dims else 0))), dims
