"""Fork detectors by name: the paper's scored miner (and the onset rules that share its MinerConfig) and the
self-calibrating `auto` detector. `mine` takes either config and returns a BatchForks either way, so the
curation, the report and evaluate-forks do not care which detector found a fork."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lerobot_fork.core.auto import AutoConfig, Calibration, calibrate, detect
from lerobot_fork.core.config import MinerConfig
from lerobot_fork.core.mine import BatchForks, mine_pairs
from lerobot_fork.errors import ForkError

DETECTORS = {"miner": MinerConfig, "auto": AutoConfig}


def detector_of(config) -> str:
    return getattr(config, "detector", "miner")


def mine(pairs: Sequence, config, pair_ids: Sequence | None = None, *, continuous_actions: Sequence[int] | None = None,
         discrete_actions: Sequence[int] = (), successes: Sequence | None = None,
         calibration: Calibration | None = None) -> BatchForks:
    """Forks of pairs (obs_s, act_s, obs_f, act_f) with `config` (MinerConfig or AutoConfig).

    auto only: continuous_actions / discrete_actions are the action columns' roles (None: every column not
    discrete is continuous); it calibrates on `successes` [(obs, act), ...] (None: the successes of the pairs),
    unless a `calibration` is given."""
    if isinstance(config, MinerConfig):
        return mine_pairs(pairs, config, pair_ids)
    if not isinstance(config, AutoConfig):
        raise ForkError(f"unknown detector config {type(config).__name__}; known: {', '.join(DETECTORS)}")
    return mine_auto(pairs, config, pair_ids, continuous_actions=continuous_actions,
                     discrete_actions=discrete_actions, successes=successes, calibration=calibration)


def _columns(continuous, discrete, adim):
    disc = tuple(int(c) for c in discrete)
    cont = tuple(c for c in range(adim) if c not in disc) if continuous is None else tuple(int(c) for c in continuous)
    bad = [c for c in (*cont, *disc) if not 0 <= c < adim]
    if bad:
        raise ForkError(f"action columns {bad} are not among the {adim} action columns", key="action")
    if set(cont) & set(disc):
        raise ForkError(f"action columns {sorted(set(cont) & set(disc))} are both continuous and discrete",
                        key="action")
    return np.asarray(cont, np.int64), np.asarray(disc, np.int64)


def mine_auto(pairs, config: AutoConfig = AutoConfig(), pair_ids=None, *, continuous_actions=None,
              discrete_actions=(), successes=None, calibration=None) -> BatchForks:
    """The auto detector on every pair, reported on the success axis like the miner: jmap[j] = the first failure
    frame matched to success frame j, score[j] = d_a[j] = e(jmap[j]), d_o[j] = the state component there,
    d_+ = 0, candidates = e > 1; tau_f is the detected failure frame and tau_s = lo(tau_f)."""
    from lerobot_fork.core.mine import _check_pairs

    pair_ids = list(range(len(pairs))) if pair_ids is None else list(pair_ids)
    if len(pair_ids) != len(pairs):
        raise ForkError(f"{len(pairs)} pairs but {len(pair_ids)} pair ids")
    arrays = _check_pairs(pairs, pair_ids, config)
    for (os_, _, of_, _), pid in zip(arrays, pair_ids):
        for name, x in (("obs_s", os_), ("obs_f", of_)):
            if not np.isfinite(x).all():
                raise ForkError(f"pair {pid}: {name} holds NaN or inf", key=name)
    cont, disc = _columns(continuous_actions, discrete_actions, arrays[0][1].shape[1])
    if calibration is None:
        if successes is None:  # the pairs' successes, each once (a success may serve several pairs)
            firsts = {}
            for k, (os_, as_, _, _) in enumerate(arrays):
                firsts.setdefault(id(pairs[k][0]), (os_, as_))
            successes = list(firsts.values())
        calibration = calibrate(successes, cont, disc, config)
    ts = np.array([len(a[0]) for a in arrays], np.int64)
    tf = np.array([len(a[2]) for a in arrays], np.int64)
    off = np.concatenate([[0], np.cumsum(ts)])
    total = int(off[-1])
    flat = {k: np.zeros(total) for k in ("d_o", "d_a", "d_plus", "score_raw", "score")}
    flat["candidates"] = np.zeros(total, np.bool_)
    flat["jmap"] = np.zeros(total, np.int64)
    tau_s, tau_f = np.zeros(len(arrays), np.int64), np.zeros(len(arrays), np.int64)
    fallback = np.zeros(len(arrays), np.bool_)
    for k, (os_, as_, of_, af_) in enumerate(arrays):
        t, fb, e, lo, hi, state = detect(os_, as_, of_, af_, calibration, cont, disc, config, with_state=True)
        jmap = np.full(ts[k], -1, np.int64)
        for i in range(len(e) - 1, -1, -1):  # the first failure frame matched to each success frame
            jmap[lo[i]:hi[i] + 1] = i
        jmap = np.maximum.accumulate(np.where(jmap < 0, 0, jmap))
        a, b = off[k], off[k + 1]
        flat["jmap"][a:b] = jmap
        flat["score_raw"][a:b] = flat["score"][a:b] = flat["d_a"][a:b] = e[jmap]
        flat["d_o"][a:b] = state[jmap]
        flat["candidates"][a:b] = e[jmap] > 1.0
        tau_s[k], tau_f[k], fallback[k] = lo[t], t, fb
    keep = np.minimum(tf, np.maximum(config.min_prefix, tau_f))
    batch = BatchForks(pair_ids, config, ts, tf, tau_s, tau_f, keep, fallback, ts.copy(), off, flat)
    object.__setattr__(batch, "calibration", calibration)
    return batch
