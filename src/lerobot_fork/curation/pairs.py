"""Which episodes form pairs: stored pair ids (a labels file or the sidecar), else initial states (optimal
one-to-one assignment, or `nearest`: each failure with its nearest success), with a threshold from the data."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lerobot_fork.core import auto_pair_distance, build_nearest_manifest, build_pair_manifest
from lerobot_fork.curation.records import EpisodeRecords
from lerobot_fork.errors import ForkError


class PairColumns(Sequence):
    """Pairs as columns: pair_id, success and failure episode [P] int64, initial-state distance [P] float64 (NaN:
    none, stored pair ids). Item k is the tuple (pair_id, success, failure, distance or None) of Python values;
    an index array or a slice gives the PairColumns of those pairs. (A tuple a pair costs about 0.2 KB.)"""

    __slots__ = ("distance", "failure", "pair_id", "success")

    def __init__(self, pair_id, success, failure, distance=None):
        self.pair_id, self.success, self.failure = (np.asarray(v, np.int64).reshape(-1)
                                                    for v in (pair_id, success, failure))
        self.distance = np.full(len(self.pair_id), np.nan) if distance is None else \
            np.asarray(distance, np.float64).reshape(-1)

    @classmethod
    def of(cls, pairs) -> PairColumns:
        """`pairs` itself, or the columns of [(pair_id, success, failure, distance or None)]."""
        if isinstance(pairs, cls):
            return pairs
        pairs = list(pairs)
        return cls([p[0] for p in pairs], [p[1] for p in pairs], [p[2] for p in pairs],
                   [np.nan if p[3] is None else p[3] for p in pairs])

    def __len__(self) -> int:
        return len(self.pair_id)

    def __getitem__(self, k):
        if isinstance(k, (slice, np.ndarray, list)):
            return PairColumns(self.pair_id[k], self.success[k], self.failure[k], self.distance[k])
        d = float(self.distance[k])
        return int(self.pair_id[k]), int(self.success[k]), int(self.failure[k]), None if np.isnan(d) else d

    def __iter__(self):
        d = [None if np.isnan(v) else v for v in self.distance.tolist()]
        return iter(zip(self.pair_id.tolist(), self.success.tolist(), self.failure.tolist(), d))

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)

    __hash__ = None


@dataclass(frozen=True)
class EpisodePairs:
    pairs: PairColumns  # iterates as [(pair_id, success episode, failure episode, init distance or None)]
    unpaired: list  # [(episode, role, reason)]
    source: str  # "stored pair ids" | "initial states" | "nearest initial state"
    skipped: list = field(default_factory=list)  # [(pair_id, reason)] pairs the miner could not use
    max_distance: float | None = None  # initial-state threshold used (None with stored pair ids)
    threshold: str | None = None  # where it came from: "given" | "auto: ..."

    def as_report(self) -> dict:
        d = self.pairs.distance[~np.isnan(self.pairs.distance)]
        return {"source": self.source, "pairs": len(self.pairs), "unpaired": len(self.unpaired),
                "max_distance": self.max_distance, "threshold": self.threshold,
                "largest_distance": float(d.max()) if len(d) else None}


PAIRINGS = ("auto", "ids", "initial", "nearest")


def pair_episodes(records, *, file=None, max_distance: float | None = None, mode: str = "auto") -> EpisodePairs:
    """Pairs from episode records (an EpisodeRecords, or record dicts: episode_index, role (else success),
    pair_id, init_state). mode: auto (stored pair ids where every episode has one, else initial states) | ids |
    initial (optimal one-to-one assignment) | nearest (each failure with its nearest success). With stored pair
    ids, each id must hold exactly one success and one failure: anything else is an error naming the pair.
    max_distance None: `auto_pair_distance` of the successes' initial states."""
    if mode not in PAIRINGS:
        raise ForkError(f"pairing must be one of {PAIRINGS}, got {mode!r}", key="pairing")
    records = EpisodeRecords.of(records)
    episode, success = records.episode, records.success
    if success.all():
        raise ForkError("the dataset has no failed episodes: nothing to mine", file=file)
    if not success.any():
        raise ForkError("the dataset has no successful episodes: no counterfactual to mine against", file=file)
    stored = bool(records.has_pair_id.all())
    if mode == "ids" and not stored:
        missing = episode[~records.has_pair_id].tolist()
        raise ForkError(f"--pairing ids: episodes {missing[:10]} have no stored pair id", file=file,
                        episode=missing[0], key="pair_id")
    if stored and mode in ("auto", "ids"):
        return EpisodePairs(_stored_pairs(records, file), [], "stored pair ids")
    if records.init_state is None or 0 in records.init_dims:
        raise ForkError("episodes have no stored pair ids and initial states of different or zero size "
                        f"({list(records.init_dims)}); cannot pair them", file=file, key="init_state")
    s_init, f_init = records.init_state[success], records.init_state[~success]  # [Ns, S], [Nf, S]
    if max_distance is None:
        max_distance = auto_pair_distance(s_init)
        threshold = f"auto: half the median nearest-neighbour distance among the {len(s_init)} successes' initial states"
        if max_distance == 0:
            raise ForkError(f"the {len(s_init)} successes all start from the same initial state, so initial states "
                            "cannot tell pairs apart; give pair ids (--labels FILE with a pair_id column)",
                            file=file, key="init_state")
    else:
        threshold = "given"
    build = build_nearest_manifest if mode == "nearest" else build_pair_manifest
    manifest = build(s_init, f_init, episode[success].tolist(), episode[~success].tolist(), max_distance=max_distance)
    pairs = PairColumns.of((p.pair_id, p.success, p.failure, p.distance) for p in manifest.pairs)
    source = "nearest initial state" if mode == "nearest" else "initial states"
    return EpisodePairs(pairs, list(manifest.unpaired), source, max_distance=float(max_distance), threshold=threshold)


def _stored_pairs(records: EpisodeRecords, file) -> PairColumns:
    """(pair id, success, failure, None) in pair-id order; a pair id held by anything but one success and one
    failure is an error naming its episodes."""
    order = np.argsort(records.pair_id, kind="stable")  # episodes of one pair id in episode order
    pid, episode, success = records.pair_id[order], records.episode[order], records.success[order]
    ids, start, count = np.unique(pid, return_index=True, return_counts=True)
    n_success = np.add.reduceat(success.astype(np.int64), start) if len(start) else start
    bad = np.flatnonzero((count != 2) | (n_success != 1))
    if len(bad):
        k = bad[0]
        eps = episode[start[k]:start[k] + count[k]].tolist()
        raise ForkError(f"pair id {int(ids[k])} is held by episodes {eps} ({int(n_success[k])} successes, "
                        f"{int(count[k] - n_success[k])} failures); a pair id must hold one success and one failure "
                        "(duplicate pair id?)", file=file, episode=eps[0], key="pair_id")
    first, second = episode[start], episode[start + 1]
    first_wins = success[start]
    succ, fail = np.where(first_wins, first, second), np.where(first_wins, second, first)
    return PairColumns(ids, succ, fail)
