import json

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.envs import RobosuiteCanEnv, RobosuiteCanEnvConfig, dataset_observation, load_env_args
from lerobot_fork.errors import ForkError
from lerobot_fork.sim.robosuite_can import default_env_args, is_success, lowdim_obs, reset_to

# A robosuite 1.4-era flat controller config, as RoboMimic v1.4 datasets store it in env_args.
OSC_POSE_1_4 = {
    "type": "OSC_POSE",
    "input_max": 1,
    "input_min": -1,
    "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
    "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
    "kp": 150,
    "damping": 1,
    "impedance_mode": "fixed",
    "kp_limits": [0, 300],
    "damping_limits": [0, 10],
    "position_limits": None,
    "orientation_limits": None,
    "uncouple_pos_ori": True,
    "control_delta": True,
    "interpolation": None,
    "ramp_ratio": 0.2,
}


def env_args_1_4() -> dict:
    return {
        "env_name": "PickPlaceCan",
        "env_version": "1.4.1",
        "type": 1,
        "env_kwargs": {
            "robots": ["Panda"],
            "controller_configs": OSC_POSE_1_4,
            "control_freq": 20,
            "has_renderer": False,
            "has_offscreen_renderer": False,
            "use_camera_obs": False,
            "use_object_obs": True,
            "reward_shaping": False,
            "ignore_done": True,
            "camera_names": ["agentview"],
            "camera_heights": 84,
            "camera_widths": 84,
        },
    }


class PickPlaceController:
    """Phase machine from FACTS.md on the dataset layout: above can, descend, close, lift, carry, lower, open,
    retreat; position action = clip(10 * (goal - eef), -1, 1). Noise-free, so a replay is exact."""

    def __init__(self, target: np.ndarray):
        self.target = np.asarray(target, dtype=np.float64)  # [3] the can's bin cell
        self.reset()

    def reset(self):
        self.phase, self.count = "above", 0

    def act(self, agent_pos: np.ndarray, env_state: np.ndarray) -> np.ndarray:
        eef, can = agent_pos[:3].astype(np.float64), env_state[7:10].astype(np.float64)  # 1.5 order: pos at 7
        grip, goal = -1.0, eef
        if self.phase == "above":
            goal = can + [0, 0, 0.08]
            if np.linalg.norm(goal - eef) < 0.01:
                self.phase = "descend"
        if self.phase == "descend":
            goal = can.copy()
            if eef[2] - can[2] < 0.012:
                self.phase = "close"
        if self.phase == "close":
            goal, grip, self.count = eef, 1.0, self.count + 1
            if self.count >= 12:
                self.phase = "lift"
        if self.phase == "lift":
            goal, grip = np.array([eef[0], eef[1], 1.05]), 1.0
            if eef[2] > 1.04:
                self.phase = "carry"
        if self.phase == "carry":
            goal, grip = np.array([self.target[0], self.target[1], 1.05]), 1.0
            if np.linalg.norm((goal - eef)[:2]) < 0.01:
                self.phase = "lower"
        if self.phase == "lower":
            goal, grip = np.array([self.target[0], self.target[1], 0.93]), 1.0
            if eef[2] < 0.94:
                self.phase, self.count = "open", 0
        if self.phase == "open":
            goal, grip, self.count = eef, -1.0, self.count + 1
            if self.count >= 10:
                self.phase = "retreat"
        if self.phase == "retreat":
            goal = np.array([eef[0], eef[1], 1.10])
        action = np.zeros(7)
        action[:3] = np.clip(10.0 * (goal - eef), -1.0, 1.0)
        action[6] = grip
        return action


class ControllerPolicy:
    """The controller behind the policy interface that `lerobot_fork.rollout.rollout_episode` drives."""

    def __init__(self, target):
        self.controller = PickPlaceController(target)

    def reset(self):
        self.controller.reset()

    def select_action(self, batch):
        a = self.controller.act(batch[OBS_STATE][0].numpy(), batch[OBS_ENV_STATE][0].numpy())
        return torch.as_tensor(a, dtype=torch.float32)[None]


def target_of(env: RobosuiteCanEnv) -> np.ndarray:
    return np.array(env.env.target_bin_placements[env.env.object_id])


# ----------------------------------------------------------------------------- no simulation


def test_load_env_args_from_a_dataset_root_a_json_and_an_hdf5(tmp_path):
    import h5py

    args = env_args_1_4()
    (tmp_path / "ds" / "meta").mkdir(parents=True)
    (tmp_path / "ds" / "meta" / "lerobot_fork.json").write_text(json.dumps({"source": {"env_args": args}}))
    assert load_env_args(tmp_path / "ds") == args
    (tmp_path / "args.json").write_text(json.dumps(args))
    assert load_env_args(tmp_path / "args.json") == args
    with h5py.File(tmp_path / "demo.hdf5", "w") as f:
        f.create_group("data").attrs["env_args"] = json.dumps(args)
    assert load_env_args(tmp_path / "demo.hdf5") == args


def test_load_env_args_errors_name_the_file(tmp_path):
    with pytest.raises(ForkError, match="nowhere"):
        load_env_args(tmp_path / "nowhere")
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "lerobot_fork.json").write_text(json.dumps({"source": {}}))
    with pytest.raises(ForkError, match="source.env_args"):
        load_env_args(tmp_path)
    (tmp_path / "bad.json").write_text(json.dumps({"env_name": "PickPlaceCan"}))
    with pytest.raises(ForkError, match="env_kwargs"):
        load_env_args(tmp_path / "bad.json")


def test_env_config_maps_env_keys_to_the_dataset_features():
    cfg = RobosuiteCanEnvConfig()
    assert cfg.type == "robosuite_can" and cfg.fps == 20 and cfg.episode_length == 400
    assert cfg.features_map == {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    assert {k: f.shape for k, f in cfg.features.items()} == {
        ACTION: (7,),
        "agent_pos": (9,),
        "environment_state": (14,),
    }
    assert cfg.gym_kwargs["env_args"] is None and cfg.gym_kwargs["horizon"] == 400
    assert cfg.gym_kwargs["recompute_obs"] is False


# ----------------------------------------------------------------------------- simulation


@pytest.mark.slow
def test_env_from_1_4_args_is_seeded_and_maps_observations(tmp_path):
    (tmp_path / "args.json").write_text(json.dumps(env_args_1_4()))
    env = RobosuiteCanEnvConfig(env_args_path=str(tmp_path / "args.json"), episode_length=5).make_env()
    try:
        assert env.env.lite_physics is False  # RoboMimic's physics
        a, _ = env.reset(seed=3)
        b, _ = env.reset(seed=3)
        c, _ = env.reset(seed=4)
        assert np.array_equal(a["environment_state"], b["environment_state"])
        assert np.array_equal(a["agent_pos"], b["agent_pos"])
        assert not np.allclose(a["environment_state"][7:10], c["environment_state"][7:10])  # can placement

        low = lowdim_obs(env.env)
        assert np.allclose(
            c["agent_pos"],
            np.concatenate([low["robot0_eef_pos"], low["robot0_eef_quat"], low["robot0_gripper_qpos"]]),
            atol=1e-6,
        )
        assert np.allclose(c["environment_state"], low["object"], atol=1e-6)
        assert c["agent_pos"].dtype == np.float32 and env.observation_space.contains(c)

        rng = np.random.default_rng(0)
        for t in range(5):
            obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7))
            assert not terminated and truncated == (t == 4) and info["is_success"] is False
            # robosuite's step observations (robomimic's rollout view) lag the post-step state by a little
            recomputed = dataset_observation(env._observe())
            assert 1e-5 < np.abs(obs["agent_pos"] - recomputed["agent_pos"]).max() < 0.02
        env.recompute_obs = True
        obs, *_ = env.step(rng.uniform(-1, 1, 7))
        assert np.array_equal(obs["agent_pos"], dataset_observation(env._observe())["agent_pos"])
        assert env.render().shape == (16, 16, 3)
    finally:
        env.close()


def test_a_perturbed_start_moves_only_the_arm_the_same_way_for_a_seed(tmp_path):
    (tmp_path / "args.json").write_text(json.dumps(env_args_1_4()))
    cfg = RobosuiteCanEnvConfig(env_args_path=str(tmp_path / "args.json"), episode_length=5)
    nominal, perturbed = cfg.make_env(), RobosuiteCanEnvConfig(**{**vars(cfg), "init_perturbation": 0.05}).make_env()
    try:
        a, b = nominal.reset(seed=3)[0], perturbed.reset(seed=3)[0]
        again = perturbed.reset(seed=3)[0]
        assert np.array_equal(b["agent_pos"], again["agent_pos"])  # drawn from the seed alone
        assert np.linalg.norm(b["agent_pos"][:3] - a["agent_pos"][:3]) > 0.02  # the eef starts elsewhere
        assert np.array_equal(a["environment_state"][7:], b["environment_state"][7:])  # the can did not move
        # its object-to-eef half is fresh: read again from the perturbed state, the same
        assert np.allclose(again["environment_state"], lowdim_obs(perturbed.env)["object"], atol=1e-6)
        assert not np.allclose(a["environment_state"][:7], b["environment_state"][:7], atol=1e-3)
        obs = perturbed.step(np.zeros(7))[0]  # the controller holds the perturbed pose, not the old goal
        assert np.linalg.norm(obs["agent_pos"][:3] - b["agent_pos"][:3]) < 0.005
        init = nominal.sim_state()
        assert np.array_equal(perturbed.reset(seed=3, options={"init_state": init})[0]["agent_pos"], a["agent_pos"])
    finally:
        nominal.close()
        perturbed.close()
    with pytest.raises(ForkError, match="init_perturbation"):
        RobosuiteCanEnv(init_perturbation=-1.0)


@pytest.mark.slow
def test_success_is_detected_on_a_scripted_demo_and_its_replays():
    from lerobot_fork.rollout import rollout_episode

    env = RobosuiteCanEnv(default_env_args())
    try:
        obs, _ = env.reset(seed=0)
        controller = PickPlaceController(target_of(env))
        states, actions, info, terminated, truncated = [env.sim_state()], [], {}, False, False
        while not (terminated or truncated):
            actions.append(controller.act(obs["agent_pos"], obs["environment_state"]))
            obs, reward, terminated, truncated, info = env.step(actions[-1])
            states.append(env.sim_state())
        assert terminated and not truncated and info["is_success"] and reward == 1.0
        assert 60 < len(actions) < 300

        # Replaying the recorded states: success holds in the last one only (the episode ended at success).
        flags = []
        for state in states:
            reset_to(env.env, state)
            flags.append(is_success(env.env))
        assert flags == [False] * (len(states) - 1) + [True]

        # Replaying the actions from the recorded initial state succeeds at the same step.
        env.reset(seed=123, options={"init_state": states[0]})
        assert np.array_equal(env.sim_state(), states[0])
        for t, a in enumerate(actions):
            _, _, terminated, _, info = env.step(a)
            assert terminated == (t == len(actions) - 1) == info["is_success"]

        # The same controller behind the policy interface, through the rollout helper.
        from lerobot.processor import PolicyProcessorPipeline

        identity = PolicyProcessorPipeline(steps=[])
        result = rollout_episode(ControllerPolicy(target_of(env)), identity, lambda a: a, env, seed=0)
        assert result.success and result.steps == len(actions) and result.sum_reward == 1.0
    finally:
        env.close()

    # Through LeRobot's vector env: is_success arrives where lerobot-eval's rollout reads it.
    vec = RobosuiteCanEnvConfig().create_envs(n_envs=1)["robosuite_can"][0]
    try:
        assert vec.call("_max_episode_steps")[0] == 400 and vec.metadata["render_fps"] == 20
        vec.reset(seed=[0])
        for t, a in enumerate(actions):
            _, _, terminated, _, info = vec.step(a[None].astype(np.float32))
            assert bool(terminated[0]) == (t == len(actions) - 1) == bool(info["is_success"][0])
    finally:
        vec.close()


@pytest.mark.slow
def test_rollouts_agree_serially_and_over_two_workers():
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_fork.policies.bc_rnn_gmm import BCRNNGMMConfig, BCRNNGMMPolicy
    from lerobot_fork.rollout import run_rollouts, success_rate

    torch.manual_seed(0)
    policy = BCRNNGMMPolicy(
        BCRNNGMMConfig(
            device="cpu",
            rnn_hidden_dim=8,
            num_modes=3,
            input_features={
                OBS_STATE: PolicyFeature(FeatureType.STATE, (9,)),
                OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (14,)),
            },
            output_features={ACTION: PolicyFeature(FeatureType.ACTION, (7,))},
        )
    )
    env_cfg = RobosuiteCanEnvConfig(episode_length=15)
    serial = run_rollouts(policy, [5, 6, 5], env_cfg, n_workers=1)
    parallel = run_rollouts(policy, [5, 6, 5], env_cfg, n_workers=2)
    assert serial == parallel
    assert serial[0] == serial[2] and serial[0].final_digest != serial[1].final_digest
    assert [r.steps for r in serial] == [15, 15, 15] and success_rate(serial) == 0.0


def test_recorded_rollouts_are_the_same_episodes_with_what_the_policy_saw_did_and_scored():
    from lerobot.configs import FeatureType, PolicyFeature

    from lerobot_fork.policies.bc_rnn_gmm import BCRNNGMMConfig, BCRNNGMMPolicy
    from lerobot_fork.rollout import run_rollouts

    torch.manual_seed(0)
    policy = BCRNNGMMPolicy(
        BCRNNGMMConfig(
            device="cpu", rnn_hidden_dim=8, num_modes=3,
            input_features={
                OBS_STATE: PolicyFeature(FeatureType.STATE, (9,)),
                OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (14,)),
            },
            output_features={ACTION: PolicyFeature(FeatureType.ACTION, (7,))},
        )
    )
    env_cfg = RobosuiteCanEnvConfig(episode_length=12)
    plain = run_rollouts(policy, [3], env_cfg)
    [(result, trace)] = run_rollouts(policy, [3], env_cfg, record=True)
    assert result == plain[0]  # recording changes nothing
    assert trace["action"].shape == (12, 7) and trace["log_prob"].shape == (12,)
    assert np.isfinite(trace["log_prob"]).all()
    assert trace["obs"]["agent_pos"].shape == (13, 9) and trace["obs"]["environment_state"].shape == (13, 14)
    # replaying the recorded actions from the same reset gives the recorded observations
    env = RobosuiteCanEnv(**env_cfg.gym_kwargs)
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs["agent_pos"], trace["obs"]["agent_pos"][0])
    for t, a in enumerate(trace["action"]):
        obs, *_ = env.step(a)
        np.testing.assert_allclose(obs["environment_state"], trace["obs"]["environment_state"][t + 1], atol=1e-9)
    env.close()
