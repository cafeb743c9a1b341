"""The robosuite 1.5.1 PickPlaceCan environment as RoboMimic datasets describe it: build it from
robomimic-style `env_args`, reset it to a stored simulator state, read its low-dim observations under
robomimic's key names, and check success. Shared by the paired-demo generator and the evaluation env.

robomimic-style env_args (stored as JSON in `data.attrs["env_args"]` of a RoboMimic HDF5):
    {"env_name": "PickPlaceCan", "env_version": "1.5.1", "type": 1, "env_kwargs": {...robosuite.make kwargs}}
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np

from lerobot_fork.errors import ForkError

ENV_NAME = "PickPlaceCan"
ROBOSUITE_ENV_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE
ROBOT = "Panda"
CONTROL_FREQ = 20  # Hz
DEFAULT_HORIZON = 400  # robomimic's rollout horizon for Can
ACTION_DIM = 7  # OSC_POSE delta (dx, dy, dz, dax, day, daz) in [-1, 1] + gripper (-1 open, +1 close)
CAMERAS = ("agentview", "robot0_eye_in_hand")  # robomimic's image cameras for Can

# Low-dim observation keys as robomimic's EnvRobosuite.get_observation writes them under robosuite 1.5.1:
# "object" (= object-state) and every robot0_* observable except proprio-state, with joint_pos and eef_vel
# observables switched on.
OBJECT_KEY = "object"  # [14]: Can_to_robot0_eef_pos, Can_to_robot0_eef_quat, Can_pos, Can_quat (1.5 order)
LOWDIM_KEYS = (
    "object",
    "robot0_eef_pos",
    "robot0_eef_quat",
    "robot0_eef_quat_site",
    "robot0_gripper_qpos",
    "robot0_gripper_qvel",
    "robot0_joint_pos",
    "robot0_joint_pos_cos",
    "robot0_joint_pos_sin",
    "robot0_joint_vel",
)


def default_controller_config() -> dict:
    """robosuite 1.5 composite BASIC controller (OSC_POSE arm, GRIP gripper), as a plain dict."""
    from robosuite.controllers import load_composite_controller_config

    return copy.deepcopy(load_composite_controller_config(controller="BASIC"))


def default_env_args() -> dict:
    """robomimic-style env_args that rebuild the RoboMimic Can env in robosuite 1.5.1 (no cameras)."""
    import robosuite

    return {
        "env_name": ENV_NAME,
        "env_version": robosuite.__version__,
        "type": ROBOSUITE_ENV_TYPE,
        "env_kwargs": {
            "robots": [ROBOT],
            "controller_configs": default_controller_config(),
            "control_freq": CONTROL_FREQ,
            "lite_physics": False,  # RoboMimic's physics; PickPlace defaults to lite_physics=True in 1.5
            "has_renderer": False,
            "has_offscreen_renderer": False,
            "use_camera_obs": False,
            "use_object_obs": True,
            "reward_shaping": False,
            "ignore_done": True,
            "camera_depths": False,
        },
    }


def _controller_config_for_1_5(config: dict, robot: str) -> dict:
    """Convert a robosuite <= 1.4 flat part config (e.g. {"type": "OSC_POSE", ...}) to a composite one."""
    from robosuite.controllers.composite.composite_controller_factory import (
        refactor_composite_controller_config,
    )

    return refactor_composite_controller_config(copy.deepcopy(config), robot, ["right"])


def env_kwargs_from_args(
    env_args: dict | None = None,
    *,
    render_cameras: list[str] | tuple[str, ...] | None = None,
    image_size: int = 84,
    horizon: int = DEFAULT_HORIZON,
) -> dict:
    """The `robosuite.make` keyword arguments (without env_name) for robomimic-style `env_args`."""
    env_args = default_env_args() if env_args is None else env_args
    if env_args.get("env_name", ENV_NAME) != ENV_NAME:
        raise ForkError(f"expected env_name {ENV_NAME!r}, got {env_args.get('env_name')!r}", key="env_args")
    kwargs = copy.deepcopy(dict(env_args.get("env_kwargs", {})))
    robots = kwargs.get("robots", [ROBOT])
    robot = robots[0] if isinstance(robots, (list, tuple)) else robots
    kwargs["robots"] = robots
    controller = kwargs.get("controller_configs") or default_controller_config()
    kwargs["controller_configs"] = _controller_config_for_1_5(controller, robot)
    kwargs.setdefault("lite_physics", False)
    kwargs.setdefault("control_freq", CONTROL_FREQ)
    kwargs.update(horizon=horizon, ignore_done=True, use_object_obs=True, has_renderer=False)
    # Camera settings follow the request only, never the stored args (robomimic overrides them likewise).
    for stale in ("camera_names", "camera_heights", "camera_widths", "render_gpu_device_id"):
        kwargs.pop(stale, None)
    if render_cameras:
        kwargs.update(
            has_offscreen_renderer=True,
            use_camera_obs=True,
            camera_names=list(render_cameras),
            camera_heights=image_size,
            camera_widths=image_size,
            camera_depths=False,
        )
    else:
        kwargs.update(has_offscreen_renderer=False, use_camera_obs=False)
    return kwargs


def make_can_env(
    env_args: dict | None = None,
    *,
    render_cameras: list[str] | tuple[str, ...] | None = None,
    image_size: int = 84,
    horizon: int = DEFAULT_HORIZON,
):
    """Build PickPlaceCan from robomimic-style env_args (default: `default_env_args()`).

    Accepts 1.4-era flat OSC_POSE controller configs. Cameras are rendered only if `render_cameras` names
    them (offscreen; set MUJOCO_GL=egl without a display). Joint-position and eef-velocity observables are
    switched on, as robomimic does.
    """
    import robosuite

    kwargs = env_kwargs_from_args(env_args, render_cameras=render_cameras, image_size=image_size, horizon=horizon)
    env = robosuite.make(ENV_NAME, **kwargs)
    for name in env.observation_names:
        if "joint_pos" in name or "eef_vel" in name:
            env.modify_observable(observable_name=name, attribute="active", modifier=True)
    return env


def sim_state(env) -> np.ndarray:
    """The flattened MuJoCo state robomimic stores in `states`.  # [S] (71 for Can)"""
    return np.array(env.sim.get_state().flatten())


def reset_to(env, state: np.ndarray, *, settle_sensors: bool = True) -> dict:
    """Set the simulator to a stored flattened state (as robomimic's reset_to) and return fresh observations.

    settle_sensors: update the observables twice, because the object-to-eef sensors read the gripper pose
    from the previous update's cache; pass False where only camera frames matter (saves a render)."""
    env.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
    env.sim.forward()
    if settle_sensors:
        env._get_observations(force_update=True)
    return env._get_observations(force_update=True)


def lowdim_obs(source) -> dict[str, np.ndarray]:
    """robomimic low-dim observations (LOWDIM_KEYS, float64 copies) from a robosuite observation dict, or from
    the env itself (observations refreshed from the current simulator state)."""
    obs = source if isinstance(source, Mapping) else source._get_observations(force_update=True)
    out = {OBJECT_KEY: np.array(obs["object-state"], dtype=np.float64)}
    for key in LOWDIM_KEYS[1:]:
        if key not in obs:
            raise ForkError(f"robosuite observation lacks {key!r}; was the env built with make_can_env?", key=key)
        out[key] = np.array(obs[key], dtype=np.float64)
    return out


def is_success(env) -> bool:
    """The task's own success test: the can in its bin and the gripper away from it."""
    return bool(env._check_success())


def can_position(env) -> np.ndarray:
    """World position of the can's body.  # [3]"""
    return np.array(env.sim.data.body_xpos[env.obj_body_id[env.obj_to_use]])


def target_bin_center(env) -> np.ndarray:
    """Centre of the can's target bin on its floor.  # [3]"""
    return np.array(env.target_bin_placements[env.object_id])


def bin_centers(env) -> np.ndarray:
    """Floor centres of the four target-bin cells, index = object id (the can's is `env.object_id`).  # [4, 3]"""
    return np.array(env.target_bin_placements)
