"""Curation rules (paper Sec. III-D, Appendix D and Table VII): pairs and mined forks in, per episode the number
of frames kept (0 = dropped) and a multiplicity (copies in the curated set) out. Successes are kept whole
(multiplicity 1) by every rule except that bc_success_equal_transitions duplicates some of them."""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lerobot_fork.errors import ForkError


@dataclass(frozen=True, slots=True)  # slots: one per train pair (80 B instead of 340 B with a __dict__)
class FailureFork:
    """One train pair as the rules see it."""

    pair_id: object
    success: object  # episode id
    failure: object  # episode id
    success_len: int
    failure_len: int
    keep_len: int  # CoP-prefix length: min(failure_len, max(min_prefix, tau_f))


class FailureForks:
    """Train pairs as the rules see them, as columns [P] (a FailureFork each costs about 0.2 KB with its ints):
    pair_id, success, failure (episode ids: int64, or objects when not all integers), success_len, failure_len,
    keep_len int64."""

    __slots__ = ("failure", "failure_len", "keep_len", "pair_id", "success", "success_len")
    FIELDS = ("pair_id", "success", "failure", "success_len", "failure_len", "keep_len")

    def __init__(self, pair_id, success, failure, success_len, failure_len, keep_len):
        self.pair_id, self.success, self.failure = (_ids(v) for v in (pair_id, success, failure))
        self.success_len, self.failure_len, self.keep_len = (np.asarray(v, np.int64).reshape(-1)
                                                             for v in (success_len, failure_len, keep_len))

    @classmethod
    def of(cls, pairs) -> FailureForks:
        """`pairs` itself, or the columns of a sequence of FailureFork."""
        if isinstance(pairs, cls):
            return pairs
        pairs = list(pairs)
        return cls(*([getattr(p, name) for p in pairs] for name in cls.FIELDS))

    def __len__(self) -> int:
        return len(self.pair_id)


def _ids(values) -> np.ndarray:
    """[n] int64 when every id is an integer, else an object array of the ids as given."""
    if isinstance(values, np.ndarray) and values.dtype.kind in "iu":
        return values.astype(np.int64, copy=False).reshape(-1)
    values = list(values)
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in values):
        return np.asarray(values, np.int64).reshape(-1)
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


@dataclass(frozen=True)
class Curation:
    rule: str
    episodes: tuple  # [E] episode ids
    keep: np.ndarray  # [E] frames kept from the start of each episode (0 = dropped)
    multiplicity: np.ndarray  # [E] copies (0 when dropped)

    def as_dict(self) -> dict:
        return {e: (int(k), int(m)) for e, k, m in zip(self.episodes, self.keep, self.multiplicity)}

    @property
    def transitions(self) -> int:
        return int((self.keep * self.multiplicity).sum())


def _build(rule, pairs: FailureForks, failure_keep, success_mult=None):
    eps = tuple(pairs.success.tolist()) + tuple(pairs.failure.tolist())
    s_keep = pairs.success_len
    f_keep = np.asarray(failure_keep, np.int64)
    keep = np.concatenate([s_keep, f_keep])
    s_mult = np.ones(len(pairs), np.int64) if success_mult is None else np.asarray(success_mult, np.int64)
    mult = np.concatenate([s_mult, (f_keep > 0).astype(np.int64)])
    return Curation(rule, eps, keep, mult)


def _lengths(pairs: FailureForks):
    return pairs.failure_len, pairs.keep_len


def cop_prefix(pairs, **_):
    return _build("cop_prefix", pairs, _lengths(pairs)[1])


def bc_all(pairs, **_):
    return _build("bc_all", pairs, _lengths(pairs)[0])


def bc_success(pairs, **_):
    return _build("bc_success", pairs, np.zeros(len(pairs), np.int64))


def bc_success_equal_transitions(pairs, seed=0, **_):
    """Successes only, some duplicated so the transitions match CoP-prefix's budget to within one episode:
    extra copies are added in a seeded order, cycling, while the next one still fits the budget."""
    s_len = pairs.success_len
    budget = int(s_len.sum() + _lengths(pairs)[1].sum())
    mult = np.ones(len(pairs), np.int64)
    total = int(s_len.sum())
    order = np.random.default_rng(seed).permutation(len(pairs))
    k = 0
    while len(pairs) and total + s_len[order[k % len(pairs)]] <= budget:
        mult[order[k % len(pairs)]] += 1
        total += int(s_len[order[k % len(pairs)]])
        k += 1
    return _build("bc_success_equal_transitions", pairs, np.zeros(len(pairs), np.int64), mult)


def midpoint_prefix(pairs, min_prefix=12, **_):
    """Failures cut at their midpoint, max(min_prefix, T_f // 2), clipped to T_f."""
    tf, _ = _lengths(pairs)
    return _build("midpoint_prefix", pairs, np.minimum(tf, np.maximum(min_prefix, tf // 2)))


def shuffled_prefix(pairs, seed=0, **_):
    """CoP's prefix lengths permuted across failures (seeded). A length longer than the failure it lands on
    is swapped with another position where both fit; only when no such swap exists is it clipped."""
    tf, keep = _lengths(pairs)
    rng = np.random.default_rng(seed)
    out = keep[rng.permutation(len(keep))]
    for i in range(len(out)):
        if out[i] <= tf[i]:
            continue
        for j in rng.permutation(len(out)):
            if out[j] <= tf[i] and out[i] <= tf[j]:
                out[i], out[j] = out[j], out[i]
                break
    return _build("shuffled_prefix", pairs, np.minimum(out, tf))


def global_median_prefix(pairs, **_):
    """One split-level cutoff: the median CoP prefix length (rounded), clipped to each failure."""
    tf, keep = _lengths(pairs)
    cut = int(np.rint(np.median(keep))) if len(keep) else 0
    return _build("global_median_prefix", pairs, np.minimum(tf, cut))


def mismatched_fork_prefix(pairs, **_):
    """Prefix lengths shifted by one pair (in pair order, cyclic), clipped to each failure."""
    tf, keep = _lengths(pairs)
    return _build("mismatched_fork_prefix", pairs, np.minimum(tf, np.roll(keep, 1)))


def late_k(pairs, k=16, **_):
    """CoP prefix extended k >= 0 frames past the fork, clipped to the failure length."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ForkError(f"late+K needs an integer K >= 0, got {k!r}", key="rule")
    tf, keep = _lengths(pairs)
    extra = min(int(k), int(tf.max()) if len(tf) else 0)  # no int64 overflow for a huge K: the clip is the same
    return _build(f"late+{k}", pairs, np.minimum(tf, keep + extra))


RULES: dict[str, Callable] = {
    "cop_prefix": cop_prefix,
    "bc_all": bc_all,
    "bc_success": bc_success,
    "bc_success_equal_transitions": bc_success_equal_transitions,
    "midpoint_prefix": midpoint_prefix,
    "shuffled_prefix": shuffled_prefix,
    "global_median_prefix": global_median_prefix,
    "mismatched_fork_prefix": mismatched_fork_prefix,
    "late_k": late_k,
}


_LATE = re.compile(r"late\+([0-9]+)")  # ASCII digits only: str.isdigit() also takes '²' and '٣'
MAX_LATE_K = 2**63 - 1  # K beyond int64 is refused (no frame count comes near it)


def parse_rule(rule: str) -> tuple[str, int | None]:
    """(name in RULES, K) of a rule name; 'late+K' (K a decimal integer >= 0) is ('late_k', K). Anything else
    is a ForkError naming the rule, raised before any data is read.

    >>> parse_rule("late+016"), parse_rule("cop_prefix")
    (('late_k', 16), ('cop_prefix', None))
    """
    if isinstance(rule, str) and rule in RULES:
        return rule, None
    match = _LATE.fullmatch(rule) if isinstance(rule, str) else None
    if match is None:
        hint = " (K a non-negative integer)" if isinstance(rule, str) and rule.startswith("late") else ""
        raise ForkError(f"unknown rule {rule!r}; known: {', '.join(RULES)} or late+K{hint}", key="rule")
    digits = match.group(1).lstrip("0") or "0"
    if len(digits) > len(str(MAX_LATE_K)) or int(digits) > MAX_LATE_K:
        raise ForkError(f"rule {rule!r}: K must be at most {MAX_LATE_K}", key="rule")
    return "late_k", int(digits)


def canonical_rule(rule: str) -> str:
    """The rule's name as outputs record it ('late+016' -> 'late+16'); refuses what parse_rule refuses."""
    name, k = parse_rule(rule)
    return f"late+{k}" if name == "late_k" and k is not None else name


def apply_rule(rule: str, pairs: Sequence[FailureFork] | FailureForks, *, seed: int = 0, min_prefix: int = 12,
               k: int = 16) -> Curation:
    """Apply a named rule to the train pairs (FailureFork objects or their FailureForks columns). 'late+16' is
    accepted for late_k with k=16.

    >>> p = [FailureFork(0, "s0", "f0", 100, 80, 30)]
    >>> apply_rule("late+16", p).as_dict()
    {'s0': (100, 1), 'f0': (46, 1)}
    """
    rule, given_k = parse_rule(rule)
    if given_k is not None:
        k = given_k
    pairs = FailureForks.of(pairs)
    bad = np.flatnonzero((pairs.keep_len < 0) | (pairs.keep_len > pairs.failure_len))
    if len(bad):
        b = bad[0]
        raise ForkError(f"pair {pairs.pair_id[b]}: keep_len {pairs.keep_len[b]} outside [0, {pairs.failure_len[b]}]")
    return RULES[rule](pairs, seed=seed, min_prefix=min_prefix, k=k)
