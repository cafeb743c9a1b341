"""Which episodes of a curated dataset form pairs: the sidecar's stored pair ids, else initial states."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_fork.core import build_pair_manifest
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class EpisodePairs:
    pairs: list  # [(pair_id, success episode, failure episode, init distance or None)]
    unpaired: list  # [(episode, role, reason)]
    source: str  # "stored pair ids" | "initial states"
    skipped: list = field(default_factory=list)  # [(pair_id, reason)] pairs the miner could not use


def pair_episodes(records: list[dict], *, file=None, max_distance: float = 1e-6) -> EpisodePairs:
    """Pairs from sidecar records (episode_index, role, pair_id, init_state). With stored pair ids, each id
    must hold exactly one success and one failure: anything else is an error naming the pair."""
    roles = {r["episode_index"]: r["role"] for r in records}
    if not any(v == "failure" for v in roles.values()):
        raise ForkError("the dataset has no failed episodes: nothing to mine", file=file)
    if not any(v == "success" for v in roles.values()):
        raise ForkError("the dataset has no successful episodes: no counterfactual to mine against", file=file)
    if all(r["pair_id"] is not None for r in records):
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
    manifest = build_pair_manifest(np.array([r["init_state"] for r in succ]), np.array([r["init_state"] for r in fail]),
                                   [r["episode_index"] for r in succ], [r["episode_index"] for r in fail],
                                   max_distance=max_distance)
    pairs = [(p.pair_id, p.success, p.failure, p.distance) for p in manifest.pairs]
    return EpisodePairs(pairs, list(manifest.unpaired), "initial states")
