"""Paired success/failure demonstrations in robosuite PickPlaceCan with the true fork recorded, written in the
RoboMimic low-dim layout (see `robomimic_file`).

Each pair: reset to a seeded initial state, record it; the success attempt and the failure attempt both start
from it (reset_to) and run the reactive expert with their own noise and style. The pair's failure mode and
fork threshold are drawn per pair; the failure leaves the expert where its progress first reaches the
threshold, and the success's true fork is the step where its own progress reaches the same threshold.
An attempt that does not behave (success not solved, failure not failing as its mode intends) is redrawn with
fresh noise; after too many, the pair gets a new initial state. Redraws are counted.

Randomness: every draw of pair i comes from SeedSequence(seed) keyed by i, so a file depends on (seed, pairs,
failure modes) only, never on the number of workers.
"""

from __future__ import annotations

import os
import random
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError
from lerobot_fork.sim import expert as ex
from lerobot_fork.sim.attempt import (
    FAILURE,
    FAMILIES,
    SUCCESS,
    Attempt,
    ForkPlan,
    family_failures,
    run_attempt,
    run_operator_attempt,
)
from lerobot_fork.sim.robomimic_file import demo_name, write_demo, write_header, write_masks

GENERATOR_VERSION = 3  # 2: demos carry lerobot_fork_command_fork; 3: the attrs name the demonstrator family
#                        (the scripted family's recorded data are unchanged since 1)
MAX_ATTEMPT_REDRAWS = 6  # per role and initial state
MAX_INITIAL_STATES = 6  # per pair
HDF5_LIBVER = ("v110", "v110")  # compact chunk indexes (files about 20 % smaller); readable by HDF5 >= 1.10


@dataclass
class Pair:
    pair_id: int
    plan: ForkPlan
    init_seed: int
    model_xml: str
    success: Attempt
    failure: Attempt
    redraws: dict  # success / failure / initial_state counts for this pair


def _seq(seed: int, *key: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed, spawn_key=tuple(int(k) for k in key))


def pair_mode(seed: int, pair_index: int, failure_modes: tuple[str, ...]) -> str:
    """Failure mode of pair i: consecutive blocks of len(modes) pairs hold each mode once, in a seeded order."""
    block, slot = divmod(pair_index, len(failure_modes))
    order = np.random.default_rng(_seq(seed, 1, block)).permutation(len(failure_modes))
    return failure_modes[int(order[slot])]


def pair_plan(seed: int, pair_index: int, failure_modes: tuple[str, ...], family: str = "scripted") -> ForkPlan:
    mode = pair_mode(seed, pair_index, failure_modes)
    low, high = family_failures(family)[mode].window
    threshold = float(np.random.default_rng(_seq(seed, 0, pair_index)).uniform(low, high))
    return ForkPlan(mode=mode, threshold=threshold, family=family)


def reset_seeded(env, init_seed: int) -> np.ndarray:
    """robosuite draws initial placements from the global numpy / random generators: seed them, reset.
    (They stay seeded, so anything robosuite draws while stepping is reproducible too.)"""
    from lerobot_fork.sim.robosuite_can import sim_state

    np.random.seed(init_seed)
    random.seed(init_seed)
    env.reset()
    return sim_state(env)


def generate_pair(env, seed: int, pair_index: int, failure_modes: tuple[str, ...], family: str = "scripted") -> Pair:
    """Generate pair `pair_index` of the file with this seed; deterministic in (seed, pair_index, modes, family).
    Both families draw the same initial states for the same seed."""
    from lerobot_fork.sim.robosuite_can import bin_centers

    plan = pair_plan(seed, pair_index, failure_modes, family)
    run = run_operator_attempt if family == "operator" else run_attempt
    redraws = {"success": 0, "failure": 0, "initial_state": 0}
    for draw in range(MAX_INITIAL_STATES):
        init_seed = int(_seq(seed, 2, pair_index, draw).generate_state(1)[0])
        init_state = reset_seeded(env, init_seed)
        model_xml = env.sim.model.get_xml()
        scene = ex.Scene.from_bin_centers(bin_centers(env), env.object_id)
        attempts = {}
        for role_index, role in enumerate((SUCCESS, FAILURE)):
            for k in range(MAX_ATTEMPT_REDRAWS):
                reset_seeded(env, init_seed)  # fresh controller and solver state for every attempt
                rng = np.random.default_rng(_seq(seed, 3, pair_index, draw, role_index, k))
                attempt = run(env, init_state, scene, plan, rng, role=role)
                if attempt.behaved:
                    attempts[role] = attempt
                    break
                redraws[role] += 1
            if role not in attempts:
                break
        if len(attempts) == 2:
            return Pair(pair_index, plan, init_seed, model_xml, attempts[SUCCESS], attempts[FAILURE], redraws)
        redraws["initial_state"] += 1
    raise RuntimeError(f"pair {pair_index}: no behaving {plan.mode} pair in {MAX_INITIAL_STATES} initial states")


# ------------------------------------------------------------------ workers

_WORKER_ENV = None


def _worker_env():
    global _WORKER_ENV
    if _WORKER_ENV is None:
        from lerobot_fork.sim.robosuite_can import make_can_env

        _WORKER_ENV = make_can_env()
        _WORKER_ENV.hard_reset = False  # reset re-initialises data and controllers without reloading the model
    return _WORKER_ENV


def _pair_job(job: tuple[int, int, tuple[str, ...], str]) -> Pair:
    seed, pair_index, modes, family = job
    return generate_pair(_worker_env(), seed, pair_index, modes, family)


def _quiet_worker():
    import logging

    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)


def _iter_pairs(seed: int, pairs: int, modes: tuple[str, ...], workers: int, family: str = "scripted"):
    jobs = [(seed, i, modes, family) for i in range(pairs)]
    if workers <= 1:
        _quiet_worker()
        yield from map(_pair_job, jobs)
        return
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(workers, initializer=_quiet_worker) as pool:
        yield from pool.imap(_pair_job, jobs)


# ------------------------------------------------------------------ the file


def _split(seed: int, pairs: int, valid_fraction: float) -> set[int]:
    n_valid = round(valid_fraction * pairs)
    if valid_fraction > 0 and pairs >= 2:
        n_valid = min(max(n_valid, 1), pairs - 1)
    rng = np.random.default_rng(_seq(seed, 4))
    return {int(i) for i in rng.choice(pairs, size=n_valid, replace=False)} if n_valid else set()


def family_settings(family: str) -> dict:
    """What a family draws per attempt (ranges), for the file's generator attributes."""
    if family == "operator":
        from lerobot_fork.sim.operator import STYLE_RANGES, OperatorStyle

        return {"style_ranges": STYLE_RANGES, "pause_steps": list(OperatorStyle.pause_steps)}
    return {"style": "expert.Style.draw", "noise": "white Gaussian on the position and rotation command"}


def _summary(values: list[int]) -> dict:
    a = np.asarray(values)
    return {"median": float(np.median(a)), "min": int(a.min()), "max": int(a.max())} if a.size else {}


def _check_args(out: Path, pairs: int, failure_modes, workers, valid_fraction, overwrite,
                family: str = "scripted") -> tuple[str, ...]:
    if family not in FAMILIES:
        raise ForkError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    known = family_failures(family)
    modes = tuple(failure_modes)
    unknown = [m for m in modes if m not in known]
    if not modes or unknown:
        raise ForkError(f"failure modes of the {family} family must be among {', '.join(known)}; "
                        f"got {', '.join(modes) or 'none'}")
    if len(set(modes)) != len(modes):
        raise ForkError(f"failure modes repeat: {', '.join(modes)}")
    if pairs < 1:
        raise ForkError(f"pairs must be >= 1, got {pairs}")
    if workers is not None and workers < 1:
        raise ForkError(f"workers must be >= 1, got {workers}")
    if not 0.0 <= valid_fraction < 1.0:
        raise ForkError(f"valid_fraction must be in [0, 1), got {valid_fraction}")
    if out.exists() and not overwrite:
        raise ForkError("output exists (pass overwrite to replace it)", file=str(out))
    if not out.parent.is_dir():
        raise ForkError("output folder does not exist", file=str(out.parent))
    return modes


def generate_can_paired(
    out: Path,
    pairs: int,
    seed: int,
    workers: int | None = None,
    failure_modes=("toss",),
    images: bool = False,
    overwrite: bool = False,
    valid_fraction: float = 0.1,
    compression: str | None = "gzip",
    progress: bool = True,
    family: str = "scripted",
) -> dict:
    """Write `pairs` success/failure pairs of PickPlaceCan to `out` (RoboMimic HDF5) and return the stats.

    workers: processes for the simulation (default: every core). failure_modes: drawn per pair from these
    (toss, drop, wrong_bin, miss), balanced in blocks. images: also render agentview and eye-in-hand 84x84
    frames from the stored states (a second pass, see `render`). valid_fraction: pairs in mask/valid.
    family: the demonstrator, "scripted" (sim/expert.py) or "operator" (sim/operator.py, a model of a person at
    a SpaceMouse, with failure modes toss, knock, dropback, hesitate).
    """
    import h5py
    from tqdm import tqdm

    from lerobot_fork import __version__
    from lerobot_fork.sim.robosuite_can import default_env_args

    out = Path(out)
    modes = _check_args(out, pairs, failure_modes, workers, valid_fraction, overwrite, family)
    workers = min(workers or os.cpu_count() or 1, pairs)
    valid = _split(seed, pairs, valid_fraction)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    started = time.perf_counter()
    redraws = {"success": 0, "failure": 0, "initial_state": 0}
    failure_redraws_by_mode = {m: 0 for m in modes}
    mode_counts = {m: 0 for m in modes}
    lengths = {SUCCESS: [], FAILURE: []}
    forks = {SUCCESS: [], FAILURE: []}
    command_lags = {m: [] for m in modes}  # failure: command_fork - fork
    masks = {"train": [], "valid": []}
    total = 0
    try:
        with h5py.File(tmp, "w", libver=HDF5_LIBVER) as f:
            data = f.create_group("data")
            pair_iter = tqdm(
                _iter_pairs(seed, pairs, modes, workers, family), total=pairs, desc="pairs", unit="pair",
                disable=not progress,
            )
            for pair in pair_iter:
                for offset, attempt in enumerate((pair.success, pair.failure)):
                    name = demo_name(2 * pair.pair_id + offset)
                    write_demo(
                        data, name,
                        states=attempt.states, actions=attempt.actions, rewards=attempt.rewards,
                        dones=attempt.dones, obs=attempt.obs, next_obs=attempt.next_obs,
                        model_xml=pair.model_xml, pair_id=pair.pair_id, role=attempt.role,
                        true_fork=attempt.fork, command_fork=attempt.command_fork,
                        failure_mode=attempt.failure_mode, compression=compression,
                    )  # fmt: skip
                    masks["valid" if pair.pair_id in valid else "train"].append(name)
                    lengths[attempt.role].append(attempt.length)
                    forks[attempt.role].append(attempt.fork)
                    if attempt.role == FAILURE and attempt.fork >= 0 and attempt.command_fork >= 0:
                        command_lags[attempt.failure_mode].append(attempt.command_fork - attempt.fork)
                    total += attempt.length
                for key, count in pair.redraws.items():
                    redraws[key] += count
                failure_redraws_by_mode[pair.plan.mode] += pair.redraws["failure"]
                mode_counts[pair.plan.mode] += 1
            write_masks(f, masks)
            generator = {
                "name": "lerobot_fork.sim.generate_can_paired",
                "generator_version": GENERATOR_VERSION,
                "package_version": __version__,
                "seed": int(seed),
                "pairs": int(pairs),
                "family": family,
                "family_settings": family_settings(family),
                "failure_modes": list(modes),
                "fork_windows": {m: list(family_failures(family)[m].window) for m in modes},
                "mode_counts": mode_counts,
                "redraws": redraws,
                "failure_redraws_by_mode": failure_redraws_by_mode,
                "valid_fraction": valid_fraction,
            }
            low_dim_s = time.perf_counter() - started
            timing = {"workers": workers, "low_dim_s": round(low_dim_s, 2),
                      "pairs_per_minute": round(60.0 * pairs / low_dim_s, 2)}  # fmt: skip
            write_header(f, env_args=default_env_args(), total=total, generator=generator)
        if images:
            from lerobot_fork.sim.render import add_images

            render_started = time.perf_counter()
            frames = add_images(tmp, workers=workers, compression=compression, progress=progress)
            timing["render_s"] = round(time.perf_counter() - render_started, 2)
            timing["render_frames_per_s"] = round(frames / max(timing["render_s"], 1e-9), 2)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return {
        "out": str(out),
        **generator,
        "demos": 2 * pairs,
        "total_samples": total,
        "lengths": {role: _summary(v) for role, v in lengths.items()},
        "true_forks": {role: _summary([x for x in v if x >= 0]) for role, v in forks.items()},
        "success_forks_undefined": int(sum(x < 0 for x in forks[SUCCESS])),
        "command_fork_lag": {m: _summary(v) for m, v in command_lags.items() if v},
        **timing,
    }
