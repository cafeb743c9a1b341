"""A gymnasium env over robosuite PickPlaceCan, as RoboMimic evaluates BC policies on Can.

Built from a dataset's robomimic-style env_args (`lerobot_fork.sim.robosuite_can.make_can_env`: 1.4-era
controller configs converted, lite_physics=False). Observations use the LeRobot dataset's layout:
    agent_pos          [9]  robot0_eef_pos 3, robot0_eef_quat 4, robot0_gripper_qpos 2: observation.state
    environment_state  [14] robomimic "object" (robosuite 1.5 order): observation.environment_state
Observations: after a step, what robosuite's step() returns, as robomimic's rollouts and this project's
scripted generator see them (`recompute_obs=True` recomputes them from the simulator state instead, as
RoboMimic's `dataset_states_to_obs` does: they differ by a few mm, robosuite samples observables during
the physics substeps). After a reset they are always recomputed from the state: what robosuite's reset()
returns has zeros in the object-to-eef half of "object" (robomimic's run_trained_agent re-reads them too).
Action: 7-D OSC_POSE delta in [-1, 1]. Success is `env._check_success()`, reported as `info["is_success"]`;
the episode terminates on success and is truncated at the horizon (400).

Initial states: `reset(seed=s)` seeds robosuite's placement sampler and robot init noise (numpy's global
RNG, restored afterwards), so a seed always gives the same can placement; `reset(options={"init_state": x})`
sets a stored flattened simulator state instead (a dataset episode's first state). `init_perturbation` > 0
perturbs a seeded start: each arm joint moves by Gaussian noise of that std (radians, drawn from the seed alone,
so every policy gets the same perturbed starts), an initial state outside the demonstrations' (robosuite's own
init noise is 0.02 rad; issue 15's "perturbed initial states").
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from lerobot_fork.errors import ForkError
from lerobot_fork.sim.robosuite_can import (
    ACTION_DIM,
    CONTROL_FREQ,
    DEFAULT_HORIZON,
    OBJECT_KEY,
    is_success,
    lowdim_obs,
    make_can_env,
    reset_to,
    sim_state,
)

STATE_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")  # concatenated into agent_pos
STATE_DIM = 9
ENV_STATE_DIM = 14
SIDECAR = Path("meta") / "lerobot_fork.json"
BLANK_FRAME_SIZE = 16  # render() without a camera: a small black frame, so lerobot-eval's videos stay cheap


def load_env_args(path: str | Path) -> dict:
    """robomimic-style env_args from a LeRobot dataset root (its `meta/lerobot_fork.json` sidecar,
    `source.env_args`), a sidecar JSON, a plain env_args JSON, or a RoboMimic HDF5 (data.attrs env_args)."""
    path = Path(path)
    if path.is_dir():
        path = path / SIDECAR
    if not path.is_file():
        raise ForkError(
            "no such file (expected a dataset root, a sidecar or env_args JSON, or an HDF5)", file=path
        )
    if path.suffix in (".hdf5", ".h5"):
        import h5py

        with h5py.File(path, "r") as f:
            if "data" not in f or "env_args" not in f["data"].attrs:
                raise ForkError("RoboMimic HDF5 without data.attrs['env_args']", file=path, key="env_args")
            return _as_env_args(f["data"].attrs["env_args"], path)
    try:
        blob = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ForkError(f"not valid JSON: {err}", file=path) from err
    if isinstance(blob, dict) and "source" in blob:
        source = blob["source"]
        if not isinstance(source, dict) or "env_args" not in source:
            raise ForkError("sidecar has no source.env_args", file=path, key="source.env_args")
        return _as_env_args(source["env_args"], path)
    return _as_env_args(blob, path)


def _as_env_args(value, path: Path) -> dict:
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        value = json.loads(value)
    if not isinstance(value, dict) or "env_kwargs" not in value:
        raise ForkError("env_args must be a dict with env_name and env_kwargs", file=path, key="env_args")
    return value


def dataset_observation(obs: dict) -> dict[str, np.ndarray]:
    """robosuite observations in the env's (= the dataset's) layout: agent_pos [9], environment_state [14]."""
    low = lowdim_obs(obs)
    return {
        "agent_pos": np.concatenate([low[k] for k in STATE_KEYS]).astype(np.float32),
        "environment_state": low[OBJECT_KEY].astype(np.float32),
    }


class RobosuiteCanEnv(gym.Env):
    """PickPlaceCan as a gymnasium env with LeRobot-style observations (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_FREQ}  # noqa: RUF012 (gymnasium API)

    def __init__(
        self,
        env_args: dict | None = None,
        horizon: int = DEFAULT_HORIZON,
        terminate_on_success: bool = True,
        recompute_obs: bool = False,
        render_camera: str | None = None,
        render_size: int = 128,
        render_mode: str = "rgb_array",
        init_perturbation: float = 0.0,
    ):
        super().__init__()
        if not init_perturbation >= 0.0:
            raise ForkError(f"init_perturbation must be >= 0 (radians), got {init_perturbation}")
        self.init_perturbation = float(init_perturbation)
        self.horizon, self.terminate_on_success = horizon, terminate_on_success
        self.recompute_obs = recompute_obs
        self.render_camera, self.render_mode = render_camera, render_mode
        self.env = make_can_env(
            env_args,
            render_cameras=[render_camera] if render_camera else None,
            image_size=render_size,
            horizon=horizon,
        )
        self._max_episode_steps = horizon  # read by lerobot-eval's rollout
        self.task = "PickPlaceCan"
        self.task_description = "pick up the can and place it in its bin"
        self.observation_space = gym.spaces.Dict(
            {
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
                "environment_state": gym.spaces.Box(-np.inf, np.inf, (ENV_STATE_DIM,), np.float32),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._raw_obs: dict | None = None
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            raw = self.env.reset()
        else:
            saved = np.random.get_state()  # robosuite samples placements from numpy's global RNG
            np.random.seed(seed)
            try:
                raw = self.env.reset()
            finally:
                np.random.set_state(saved)
        init_state = (options or {}).get("init_state")
        if init_state is not None:
            raw = reset_to(self.env, np.asarray(init_state))
        elif seed is not None and self.init_perturbation > 0.0:
            raw = self._perturb_arm(seed)
        else:
            raw = self._observe()
        self._raw_obs, self._t = raw, 0
        return dataset_observation(raw), {"is_success": False}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        raw, reward, _, _ = self.env.step(action)
        if self.recompute_obs:
            raw = self._observe()
        self._raw_obs = raw
        self._t += 1
        success = is_success(self.env)
        terminated = bool(success and self.terminate_on_success)
        truncated = bool(not terminated and self._t >= self.horizon)
        return dataset_observation(raw), float(reward), terminated, truncated, {"is_success": success}

    def _perturb_arm(self, seed: int) -> dict:
        """Move each arm joint by N(0, init_perturbation) drawn from the seed; fresh observations."""
        robot = self.env.robots[0]
        joints = np.asarray(robot._ref_joint_pos_indexes)
        noise = np.random.default_rng([seed, 15]).normal(0.0, self.init_perturbation, len(joints))
        self.env.sim.data.qpos[joints] += noise
        self.env.sim.data.qvel[robot._ref_joint_vel_indexes] = 0.0
        self.env.sim.forward()
        arm = robot.part_controllers[robot.arms[0]]  # its goal is where the arm was: reset it to where it is
        arm.update(force=True)
        arm.reset_goal(arm._goal_update_mode)
        self.env._get_observations(force_update=True)  # the object-to-eef sensors read the previous update's pose
        return self._observe()

    def _observe(self) -> dict:
        """Observations computed from the current simulator state (as robomimic's `reset_to` returns)."""
        self.env.sim.forward()
        return self.env._get_observations(force_update=True)

    def sim_state(self) -> np.ndarray:
        """The flattened simulator state (as RoboMimic's `states`).  # [S]"""
        return sim_state(self.env)

    def render(self) -> np.ndarray:
        """RGB frame [H, W, 3] uint8 from `render_camera`, or a small black frame when no camera is set."""
        if not self.render_camera:
            return np.zeros((BLANK_FRAME_SIZE, BLANK_FRAME_SIZE, 3), dtype=np.uint8)
        image = self._raw_obs[f"{self.render_camera}_image"]
        return np.ascontiguousarray(image[::-1])  # robosuite's OpenGL convention is bottom-up

    def close(self):
        self.env.close()
