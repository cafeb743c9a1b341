"""Which episodes form pairs: stored pair ids (a labels file or the sidecar), else initial states (optimal
one-to-one assignment, or `nearest`: each failure with its nearest success), with a threshold from the data."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_fork.core import auto_pair_distance, build_nearest_manifest, build_pair_manifest
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class EpisodePairs:
    pairs: list  # [(pair_id, success episode, failure episode, init distance or None)]
    unpaired: list  # [(episode, role, reason)]
    source: str  # "stored pair ids" | "initial states" | "nearest initial state"
    skipped: list = field(default_factory=list)  # [(pair_id, reason)] pairs the miner could not use
    max_distance: float | None = None  # initial-state threshold used (None with stored pair ids)
    threshold: str | None = None  # where it came from: "given" | "auto: ..."

    def as_report(self) -> dict:
        d = [p[3] for p in self.pairs if p[3] is not None]
        return {"source": self.source, "pairs": len(self.pairs), "unpaired": len(self.unpaired),
                "max_distance": self.max_distance, "threshold": self.threshold,
                "largest_distance": max(d) if d else None}


PAIRINGS = ("auto", "ids", "initial", "nearest")


def pair_episodes(records: list[dict], *, file=None, max_distance: float | None = None,
                  mode: str = "auto") -> EpisodePairs:
    """Pairs from episode records (episode_index, role, pair_id, init_state). mode: auto (stored pair ids where
    every episode has one, else initial states) | ids | initial (optimal one-to-one assignment) | nearest (each
    failure with its nearest success). With stored pair ids, each id must hold exactly one success and one
    failure: anything else is an error naming the pair. max_distance None: `auto_pair_distance` of the
    successes' initial states."""
    if mode not in PAIRINGS:
        raise ForkError(f"pairing must be one of {PAIRINGS}, got {mode!r}", key="pairing")
    roles = {r["episode_index"]: r["role"] for r in records}
    if not any(v == "failure" for v in roles.values()):
        raise ForkError("the dataset has no failed episodes: nothing to mine", file=file)
    if not any(v == "success" for v in roles.values()):
        raise ForkError("the dataset has no successful episodes: no counterfactual to mine against", file=file)
    stored = all(r["pair_id"] is not None for r in records)
    if mode == "ids" and not stored:
        missing = [r["episode_index"] for r in records if r["pair_id"] is None]
        raise ForkError(f"--pairing ids: episodes {missing[:10]} have no stored pair id", file=file,
                        episode=missing[0], key="pair_id")
    if stored and mode in ("auto", "ids"):
        groups: dict = {}
        for r in records:
            groups.setdefault(r["pair_id"], []).append(r)
        pairs = []
        for pid in sorted(groups):
            members = groups[pid]
            succ = [m["episode_index"] for m in members if m["role"] == "success"]
            fail = [m["episode_index"] for m in members if m["role"] == "failure"]
            if len(succ) != 1 or len(fail) != 1:
                eps = [m["episode_index"] for m in members]
                raise ForkError(f"pair id {pid} is held by episodes {eps} ({len(succ)} successes, {len(fail)} "
                                "failures); a pair id must hold one success and one failure (duplicate pair id?)",
                                file=file, episode=eps[0], key="pair_id")
            pairs.append((int(pid), succ[0], fail[0], None))
        return EpisodePairs(pairs, [], "stored pair ids")
    succ = [r for r in records if r["role"] == "success"]
    fail = [r for r in records if r["role"] == "failure"]
    dims = {len(r["init_state"]) for r in records}
    if len(dims) != 1 or 0 in dims:
        raise ForkError("episodes have no stored pair ids and initial states of different or zero size "
                        f"({sorted(dims)}); cannot pair them", file=file, key="init_state")
    s_init = np.array([r["init_state"] for r in succ], np.float64)  # [Ns, S]
    f_init = np.array([r["init_state"] for r in fail], np.float64)  # [Nf, S]
    if max_distance is None:
        max_distance = auto_pair_distance(s_init)
        threshold = f"auto: half the median nearest-neighbour distance among the {len(succ)} successes' initial states"
        if max_distance == 0:
            raise ForkError(f"the {len(succ)} successes all start from the same initial state, so initial states "
                            "cannot tell pairs apart; give pair ids (--labels FILE with a pair_id column)",
                            file=file, key="init_state")
    else:
        threshold = "given"
    build = build_nearest_manifest if mode == "nearest" else build_pair_manifest
    manifest = build(s_init, f_init, [r["episode_index"] for r in succ], [r["episode_index"] for r in fail],
                     max_distance=max_distance)
    pairs = [(p.pair_id, p.success, p.failure, p.distance) for p in manifest.pairs]
    source = "nearest initial state" if mode == "nearest" else "initial states"
    return EpisodePairs(pairs, list(manifest.unpaired), source, max_distance=float(max_distance), threshold=threshold)
