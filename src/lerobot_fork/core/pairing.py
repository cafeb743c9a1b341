"""Pair manifest: match successes to failures one to one by initial-state distance (paper Appendix A)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class Pair:
    pair_id: int
    success: object  # episode id of the success
    failure: object  # episode id of the failure
    distance: float  # ||s0_success - s0_failure||


@dataclass(frozen=True)
class PairManifest:
    pairs: tuple[Pair, ...]
    unpaired: tuple[tuple[object, str, str], ...]  # (episode id, role, reason)
    max_distance: float

    @property
    def largest_distance(self) -> float:
        return max((p.distance for p in self.pairs), default=0.0)


def build_pair_manifest(success_init, failure_init, success_ids=None, failure_ids=None,
                        max_distance: float = 1e-6) -> PairManifest:
    """Optimal one-to-one assignment (scipy linear_sum_assignment) of successes [Ns, S] to failures [Nf, S]
    on Euclidean initial-state distance. Matches farther than `max_distance`, and the episodes left over when
    the counts differ, are listed as unpaired with the reason, never kept. Pair ids follow the success order.

    >>> m = build_pair_manifest(np.array([[0.0], [5.0]]), np.array([[5.0], [0.0], [9.0]]))
    >>> [(p.success, p.failure) for p in m.pairs], [u[:2] for u in m.unpaired]
    ([(0, 1), (1, 0)], [(2, 'failure')])
    """
    s = np.atleast_2d(np.asarray(success_init, np.float64))
    f = np.atleast_2d(np.asarray(failure_init, np.float64))
    success_ids = list(range(len(s))) if success_ids is None else list(success_ids)
    failure_ids = list(range(len(f))) if failure_ids is None else list(failure_ids)
    if len(success_ids) != len(s) or len(failure_ids) != len(f):
        raise ForkError("episode ids and initial states differ in number")
    if len(s) and len(f) and s.shape[1] != f.shape[1]:
        raise ForkError(f"initial states differ in size: successes {s.shape[1]}, failures {f.shape[1]}")
    for arr, ids, role in ((s, success_ids, "success"), (f, failure_ids, "failure")):
        bad = ~np.isfinite(arr).all(axis=1) if len(arr) else np.zeros(0, bool)
        if bad.any():
            raise ForkError(f"initial state holds NaN or inf ({role})", episode=ids[int(np.argmax(bad))])
    pairs, unpaired = [], []
    used_s, used_f = set(), set()
    if len(s) and len(f):
        dist = np.linalg.norm(s[:, None, :] - f[None, :, :], axis=-1)  # [Ns, Nf]
        rows, cols = linear_sum_assignment(dist)
        for r, c in sorted(zip(rows, cols)):
            d = float(dist[r, c])
            if d > max_distance:
                unpaired.append((success_ids[r], "success", f"nearest failure {failure_ids[c]} at {d:.3g} > {max_distance:g}"))
                unpaired.append((failure_ids[c], "failure", f"nearest success {success_ids[r]} at {d:.3g} > {max_distance:g}"))
            else:
                pairs.append(Pair(len(pairs), success_ids[r], failure_ids[c], d))
            used_s.add(r)
            used_f.add(c)
    unpaired += [(success_ids[r], "success", "no failure left to pair with") for r in range(len(s)) if r not in used_s]
    unpaired += [(failure_ids[c], "failure", "no success left to pair with") for c in range(len(f)) if c not in used_f]
    return PairManifest(tuple(pairs), tuple(unpaired), float(max_distance))


AUTO_DISTANCE_FRACTION = 0.5  # a partner lies within half the typical spacing of distinct initial states


def auto_pair_distance(success_init) -> float:
    """A pairing threshold from the data: half the median distance from each success's initial state [Ns, S] to
    the nearest other success's. Two attempts from one initial state lie closer together than that; a failure
    within it of a success is nearer to it than to any typical neighbour. inf with fewer than two successes; 0
    when all successes share one initial state (the initial states cannot tell pairs apart).

    >>> auto_pair_distance(np.array([[0.0], [1.0], [3.0]]))
    0.5
    """
    s = np.atleast_2d(np.asarray(success_init, np.float64))
    if len(s) < 2:
        return float("inf")
    dist = np.linalg.norm(s[:, None, :] - s[None, :, :], axis=-1)  # [Ns, Ns]
    np.fill_diagonal(dist, np.inf)
    return float(AUTO_DISTANCE_FRACTION * np.median(dist.min(axis=1)))


def build_nearest_manifest(success_init, failure_init, success_ids=None, failure_ids=None,
                           max_distance: float = float("inf")) -> PairManifest:
    """Each failure [Nf, S] paired with the success [Ns, S] nearest to its initial state (a success may serve
    several failures; paper Sec. VII-a, logs without exact resets). Failures farther than `max_distance` and
    successes no failure chose are listed as unpaired with the reason. Pair ids follow the failure order.

    >>> m = build_nearest_manifest(np.array([[0.0], [5.0]]), np.array([[0.2], [0.1], [9.0]]), max_distance=1.0)
    >>> [(p.success, p.failure) for p in m.pairs], [u[:2] for u in m.unpaired]
    ([(0, 0), (0, 1)], [(2, 'failure'), (1, 'success')])
    """
    s = np.atleast_2d(np.asarray(success_init, np.float64))
    f = np.atleast_2d(np.asarray(failure_init, np.float64))
    success_ids = list(range(len(s))) if success_ids is None else list(success_ids)
    failure_ids = list(range(len(f))) if failure_ids is None else list(failure_ids)
    if not len(s) or not len(f):
        raise ForkError("nearest pairing needs at least one success and one failure")
    if s.shape[1] != f.shape[1]:
        raise ForkError(f"initial states differ in size: successes {s.shape[1]}, failures {f.shape[1]}")
    dist = np.linalg.norm(f[:, None, :] - s[None, :, :], axis=-1)  # [Nf, Ns]
    nearest = np.argmin(dist, axis=1)  # [Nf] first index on ties: deterministic
    pairs, unpaired, used = [], [], set()
    for c, r in enumerate(nearest):
        d = float(dist[c, r])
        if d > max_distance:
            unpaired.append((failure_ids[c], "failure", f"nearest success {success_ids[r]} at {d:.3g} > {max_distance:g}"))
        else:
            pairs.append(Pair(len(pairs), success_ids[r], failure_ids[c], d))
            used.add(int(r))
    unpaired += [(success_ids[r], "success", "no failure has it as its nearest success")
                 for r in range(len(s)) if r not in used]
    return PairManifest(tuple(pairs), tuple(unpaired), float(max_distance))
