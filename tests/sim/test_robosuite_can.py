"""The robosuite 1.5.1 Can env as RoboMimic builds it."""

import json

import numpy as np
import pytest

from lerobot_fork.errors import ForkError
from lerobot_fork.sim.robosuite_can import (
    LOWDIM_KEYS,
    default_env_args,
    env_kwargs_from_args,
    is_success,
    lowdim_obs,
    make_can_env,
    reset_to,
    sim_state,
)

OSC_POSE_1_4 = {  # a robosuite 1.4-era flat controller config, as RoboMimic v1.4 files store it
    "type": "OSC_POSE", "input_max": 1, "input_min": -1,
    "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5], "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
    "kp": 150, "damping": 1, "impedance_mode": "fixed", "kp_limits": [0, 300], "damping_limits": [0, 10],
    "position_limits": None, "orientation_limits": None, "uncouple_pos_ori": True, "control_delta": True,
    "interpolation": None, "ramp_ratio": 0.2,
}  # fmt: skip


def test_default_env_args_are_robomimic_style_json():
    args = json.loads(json.dumps(default_env_args()))
    assert args["env_name"] == "PickPlaceCan" and args["type"] == 1
    kwargs = args["env_kwargs"]
    assert kwargs["controller_configs"]["type"] == "BASIC"
    assert kwargs["controller_configs"]["body_parts"]["right"]["type"] == "OSC_POSE"
    assert (kwargs["control_freq"], kwargs["lite_physics"], kwargs["reward_shaping"]) == (20, False, False)
    assert kwargs["use_object_obs"] and kwargs["ignore_done"] and not kwargs["use_camera_obs"]


def test_flat_1_4_controller_configs_become_composite():
    args = default_env_args()
    args["env_kwargs"]["controller_configs"] = OSC_POSE_1_4
    kwargs = env_kwargs_from_args(args)
    arm = kwargs["controller_configs"]["body_parts"]["right"]
    assert arm["type"] == "OSC_POSE" and arm["gripper"] == {"type": "GRIP"}


def test_cameras_follow_the_request_not_the_stored_args():
    args = default_env_args()
    args["env_kwargs"].update(camera_names=["frontview"], camera_heights=256)
    plain = env_kwargs_from_args(args)
    assert "camera_names" not in plain and not plain["has_offscreen_renderer"]
    cams = env_kwargs_from_args(args, render_cameras=["agentview"], image_size=64)
    assert cams["camera_names"] == ["agentview"] and cams["camera_heights"] == 64 and cams["use_camera_obs"]


def test_other_envs_are_refused():
    with pytest.raises(ForkError, match="PickPlaceCan"):
        env_kwargs_from_args({"env_name": "Lift", "type": 1, "env_kwargs": {}})


@pytest.mark.slow
def test_env_observations_reset_and_success():
    env = make_can_env()
    np.random.seed(0)
    env.reset()
    state = sim_state(env)  # [S]
    obs = lowdim_obs(reset_to(env, state))
    assert set(obs) == set(LOWDIM_KEYS)
    shapes = {k: v.shape for k, v in obs.items()}
    assert shapes["object"] == (14,) and shapes["robot0_eef_pos"] == (3,) and shapes["robot0_gripper_qpos"] == (2,)
    assert shapes["robot0_joint_pos"] == (7,)
    can = env.sim.data.body_xpos[env.obj_body_id[env.obj_to_use]]
    np.testing.assert_allclose(obs["object"][7:10], can)  # robosuite 1.5 order: to_eef(7) then pos, quat
    assert np.linalg.norm(obs["object"][:3]) > 0.05  # the relative part is filled in after reset_to
    assert not is_success(env)
    for _ in range(5):
        env.step(np.r_[np.ones(3), np.zeros(3), -1.0])
    moved = lowdim_obs(env)
    assert not np.allclose(moved["robot0_eef_pos"], obs["robot0_eef_pos"])
    back = lowdim_obs(reset_to(env, state))
    for key in LOWDIM_KEYS:
        np.testing.assert_allclose(back[key], obs[key], atol=1e-9, err_msg=key)
    # an env rebuilt from the 1.4-era args reaches the same observation from the same state
    args = default_env_args()
    args["env_kwargs"]["controller_configs"] = OSC_POSE_1_4
    other = make_can_env(args)
    other.reset()
    np.testing.assert_allclose(lowdim_obs(reset_to(other, state))["robot0_eef_pos"], obs["robot0_eef_pos"])
