"""Synthetic success/failure pairs with a divergence planted at a known step (tests, benchmarks, demos)."""

import numpy as np


def planted_pair(rng, ts=120, fork=60, tf=None, dim=6, adim=3, noise=0.01, warp=0.0, jump=1.0, task=None, start=None):
    """A success and a failure that follow one smooth path until `fork` (in success time), then the failure
    acts differently (a constant action offset) and its state drifts away along that action.

    tf: failure length. The failure runs the shared path on its own clock u_f = linspace(0, 1, tf) ** (1 + warp)
    and forks where it reaches the success's progress at `fork`.
    task: (basis [4, dim], adir [4, adim]) shared by the pairs of one task (None: drawn for this pair);
    start: [dim] offset of this pair's initial state (both attempts), None for none.
    Returns obs_s [ts, dim], act_s [ts, adim], obs_f [tf, dim], act_f [tf, adim], true fork index in the failure.
    """
    tf = ts if tf is None else tf
    basis, adir = (rng.normal(size=(4, dim)), rng.normal(size=(4, adim))) if task is None else task
    shift = np.zeros(dim) if start is None else np.asarray(start)

    def path(u):  # u in [0, 1], smooth
        feats = np.stack([np.sin(3 * u), np.cos(2 * u), u, u ** 2], -1)
        return feats @ basis + shift, feats @ adir

    us = np.linspace(0, 1, ts)
    obs_s, act_s = path(us)
    u_fork = us[fork]
    # failure clock: same progress map, optionally warped (faster or slower), reaching u_fork at f_fork
    uf = np.linspace(0, 1, tf) ** (1.0 + warp)
    f_fork = int(np.searchsorted(uf, u_fork))
    obs_f, act_f = path(uf)
    off = rng.normal(size=adim)
    off = jump * off / np.linalg.norm(off)
    odir = rng.normal(size=dim)
    odir /= np.linalg.norm(odir)
    steps = np.arange(tf) - f_fork
    act_f[f_fork:] += off
    obs_f[f_fork + 1:] += 0.05 * jump * steps[f_fork + 1:, None] * odir
    obs_s = obs_s + noise * rng.normal(size=obs_s.shape)
    obs_f = obs_f + noise * rng.normal(size=obs_f.shape)
    act_s = act_s + noise * rng.normal(size=act_s.shape)
    act_f = act_f + noise * rng.normal(size=act_f.shape)
    return obs_s, act_s, obs_f, act_f, f_fork


def planted_task(rng, pairs=12, dim=6, adim=3, lengths=(90, 130), fork_range=(0.3, 0.7), noise=0.01, warp=0.2,
                 jump=1.0, start_spread=0.05):
    """`pairs` planted pairs of one task (one shared path), as a dataset of paired attempts: each pair starts from
    its own offset (normal, std start_spread), has its own lengths, fork (a fraction of the success) and time
    warp of the failure in [-warp, warp]. Returns [(obs_s, act_s, obs_f, act_f, fork), ...]."""
    task = (rng.normal(size=(4, dim)), rng.normal(size=(4, adim)))
    out = []
    for _ in range(pairs):
        ts = int(rng.integers(lengths[0], lengths[1] + 1))
        tf = int(rng.integers(lengths[0], lengths[1] + 1))
        fork = int(ts * rng.uniform(*fork_range))
        out.append(planted_pair(rng, ts, fork, tf, dim, adim, noise, float(rng.uniform(-warp, warp)), jump, task,
                                start_spread * rng.normal(size=dim)))
    return out


def embedded_task(seed, pairs=12, dim=128, nuisance=1.0, noise=0.2):
    """A planted task (`planted_task`, action jump 0.5) seen through a random linear embedding into `dim` columns, as
    an image encoder's latents: each pair's attempts also carry a constant of their own in every column (std
    `nuisance`: what tells episodes apart, where the can stands, the light) and per-frame noise (std `noise`).
    Returns [(obs_s, act_s, obs_f, act_f, fork), ...]."""
    rng = np.random.default_rng(seed)
    task = planted_task(rng, pairs=pairs, noise=0.01, jump=0.5)
    mix = rng.normal(size=(6, dim)) / np.sqrt(6)
    out = []
    for os_, as_, of_, af_, fork in task:
        c = nuisance * rng.normal(size=dim)
        out.append((os_ @ mix + c + noise * rng.normal(size=(len(os_), dim)), as_,
                    of_ @ mix + c + noise * rng.normal(size=(len(of_), dim)), af_, fork))
    return out
