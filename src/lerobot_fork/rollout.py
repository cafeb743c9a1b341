"""Closed-loop rollouts of a LeRobot policy on the robosuite Can env, serially or over worker processes.

Each episode is seeded on its own: the env's initial state comes from `reset(seed=seed)` (or from a stored
simulator state), and torch's global RNG (the GMM's mode sampling) is seeded with the same seed before the
episode. Workers run one thread each, as does the serial path, so an episode gives the same result
whichever process runs it, and `n_workers=1` and `n_workers=2` agree seed for seed.

    >>> path = "OUT/checkpoints/last/pretrained_model"
    >>> results = run_rollouts(path, seeds=range(50), n_workers=2)  # doctest: +SKIP
    >>> success_rate(results)  # doctest: +SKIP
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import multiprocessing
import os
import time
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np
import torch

from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one rollout."""

    seed: int
    success: bool
    steps: int  # env steps taken (<= horizon; fewer when it succeeded early)
    sum_reward: float
    final_digest: str  # sha1 of the final flattened simulator state: equal digests = identical episodes


def success_rate(results: Sequence[EpisodeResult]) -> float:
    """Fraction of successful episodes."""
    return float(np.mean([r.success for r in results])) if results else 0.0


def load_policy(path: str | Path, device: str = "cpu"):
    """(policy, preprocessor, postprocessor) from a `save_pretrained` directory (e.g. a lerobot-train
    `checkpoints/<step>/pretrained_model`) holding config.json, model.safetensors and the processor JSONs."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from lerobot_fork.plugins import register_plugins

    register_plugins()
    path = Path(path)
    if not (path / "config.json").is_file():
        raise ForkError("not a saved policy (no config.json)", file=path)
    cfg = PreTrainedConfig.from_pretrained(path)
    cfg.device = device
    policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    preprocessor, postprocessor = make_pre_post_processors(
        cfg, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
    )
    return policy, preprocessor, postprocessor


def default_processors(policy):
    """Pre/post-processors built from the policy's config without dataset stats (enough for IDENTITY
    normalization, bc_rnn_gmm's default)."""
    from lerobot.policies.factory import make_pre_post_processors

    return make_pre_post_processors(policy.config)


def rollout_episode(policy, preprocessor, postprocessor, env, seed: int, init_state=None,
                    trace: dict | None = None) -> EpisodeResult:
    """Run one episode of `policy` in a `RobosuiteCanEnv` until success or the horizon.

    trace: a dict to fill with the episode, step by step: "obs" {env key: [T + 1, ...]} (what the policy saw
    before each step, then the last observation), "action" [T, A] (what it executed) and, for a policy that
    reports it (bc_rnn_gmm's `last_action_log_prob`), "log_prob" [T] of each action under the policy."""
    from lerobot.envs.utils import preprocess_observation

    torch.manual_seed(seed)
    policy.reset()
    options = None if init_state is None else {"init_state": init_state}
    obs, info = env.reset(seed=seed, options=options)
    success, total, steps, done = False, 0.0, 0, False
    seen, actions, log_probs = [obs], [], []
    while not done:
        batch = preprocessor(preprocess_observation(obs))
        with torch.inference_mode():
            action = postprocessor(policy.select_action(batch))
        action = action[0].cpu().numpy()
        if trace is not None:
            actions.append(action)
            lp = getattr(policy, "last_action_log_prob", None)
            log_probs.append(np.nan if lp is None else float(lp[0]))
        obs, reward, terminated, truncated, info = env.step(action)
        steps, total = steps + 1, total + reward
        success = success or bool(info["is_success"])
        done = terminated or truncated
        if trace is not None:
            seen.append(obs)
    if trace is not None:
        trace["obs"] = {k: np.stack([np.asarray(o[k]) for o in seen]) for k in seen[0]}
        trace["action"] = np.stack(actions)
        trace["log_prob"] = np.asarray(log_probs, np.float64)
    digest = hashlib.sha1(np.ascontiguousarray(env.sim_state()).tobytes()).hexdigest()
    return EpisodeResult(seed=int(seed), success=success, steps=steps, sum_reward=total, final_digest=digest)


@contextmanager
def _torch_threads(n: int):
    saved = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(saved)


# Per-worker state, built once by `_init_worker`.
_WORKER: dict = {}


def _init_worker(policy_spec, env_kwargs: dict) -> None:
    from lerobot_fork.envs.robosuite_can_env import RobosuiteCanEnv

    torch.set_num_threads(1)
    if isinstance(policy_spec, (str, Path)):
        policy, pre, post = load_policy(policy_spec)
    else:
        policy, pre, post = policy_spec
    policy.eval()
    _WORKER.update(policy=policy, pre=pre, post=post, env=RobosuiteCanEnv(**env_kwargs))


def _run_in_worker(task: tuple[int, object, bool]):
    seed, init_state, record = task
    w = _WORKER
    trace = {} if record else None
    result = rollout_episode(w["policy"], w["pre"], w["post"], w["env"], seed, init_state, trace)
    return (result, trace) if record else result


def _ping(_: object = None) -> int:
    time.sleep(0.2)
    return os.getpid()


def _resolve_policy(policy):
    from lerobot.policies.pretrained import PreTrainedPolicy

    if isinstance(policy, PreTrainedPolicy):
        return (policy, *default_processors(policy))
    return policy


def _tasks(seeds: Sequence[int], init_states, record: bool = False) -> list[tuple[int, object, bool]]:
    seeds = [int(s) for s in seeds]
    if init_states is None:
        return [(s, None, record) for s in seeds]
    if len(init_states) != len(seeds):
        raise ForkError(f"{len(init_states)} init_states for {len(seeds)} seeds", key="init_states")
    return [(s, x, record) for s, x in zip(seeds, init_states, strict=True)]


class RolloutPool:
    """Worker processes (spawned, one torch thread each), each holding the policy and its own env.

    policy: a saved-policy directory (see `load_policy`), a `PreTrainedPolicy` (its processors built from
        its config, no dataset stats), or a (policy, preprocessor, postprocessor) triple.
    env_cfg: a `RobosuiteCanEnvConfig` (default: default env_args, horizon 400).

        with RolloutPool(path, n_workers=2) as pool:
            results = pool.run(range(50))
    """

    def __init__(self, policy, env_cfg=None, n_workers: int = 2):
        from lerobot_fork.envs.configs import RobosuiteCanEnvConfig

        if n_workers < 1:
            raise ForkError(f"n_workers must be >= 1, got {n_workers}", key="n_workers")
        self.n_workers = n_workers
        env_kwargs = (env_cfg or RobosuiteCanEnvConfig()).gym_kwargs
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=n_workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(_resolve_policy(policy), env_kwargs),
        )

    def warm_up(self) -> None:
        """Block until every worker has started and built its policy and env (for timing without startup)."""
        pids: set[int] = set()
        while len(pids) < self.n_workers:
            pids |= set(self._pool.map(_ping, range(self.n_workers)))

    def run(
        self, seeds: Sequence[int], init_states: Sequence[np.ndarray] | None = None, record: bool = False
    ) -> list:
        """One episode per seed (optionally reset to init_states[i]); results in seed order (with record:
        (result, trace) pairs, the trace as `rollout_episode` fills it)."""
        return list(self._pool.map(_run_in_worker, _tasks(seeds, init_states, record), chunksize=1))

    def close(self) -> None:
        self._pool.shutdown()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_rollouts(
    policy,
    seeds: Sequence[int],
    env_cfg=None,
    n_workers: int = 1,
    init_states: Sequence[np.ndarray] | None = None,
    record: bool = False,
) -> list:
    """Roll `policy` out once per seed and return the results in seed order.

    policy, env_cfg: as for `RolloutPool`. n_workers: 1 runs in this process (one torch thread); more
    starts a `RolloutPool`. init_states: optional stored simulator states, one per seed, to reset to
    instead of the seeded placement sampler. record: (result, trace) pairs instead (see `rollout_episode`).
    """
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig

    tasks = _tasks(seeds, init_states, record)
    if n_workers < 1:
        raise ForkError(f"n_workers must be >= 1, got {n_workers}", key="n_workers")
    if n_workers > 1:
        with RolloutPool(policy, env_cfg, n_workers) as pool:
            return pool.run(seeds, init_states, record)
    env_kwargs = (env_cfg or RobosuiteCanEnvConfig()).gym_kwargs
    with _torch_threads(1):
        _init_worker(_resolve_policy(policy), env_kwargs)
        try:
            return [_run_in_worker(task) for task in tasks]
        finally:
            _WORKER.pop("env").close()
            _WORKER.clear()
