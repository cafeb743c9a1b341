"""`MonitoredEnv`: the scores a recorded attempt gets through the env equal `episode_scores`; stop_on_alarm ends
the episode at the first alarm as a predicted failure; every episode's trace is written when it ends."""

import json

import gymnasium as gym
import numpy as np
import pytest

from lerobot_fork.core.monitor import build_library, calibrate_threshold, episode_scores
from lerobot_fork.core.synthetic import planted_task
from lerobot_fork.monitor.gym_wrapper import MonitoredEnv


class Replay(gym.Env):
    """Plays back one recorded attempt: observation t is obs[t] split into two keys; success at the end."""

    def __init__(self, obs):
        self.obs = obs
        self.observation_space = gym.spaces.Dict({"a": gym.spaces.Box(-np.inf, np.inf, (2,)),
                                                  "b": gym.spaces.Box(-np.inf, np.inf, (obs.shape[1] - 2,))})
        self.action_space = gym.spaces.Box(-np.inf, np.inf, (3,))

    def _get(self):
        o = self.obs[min(self.t, len(self.obs) - 1)]
        return {"a": o[:2], "b": o[2:]}

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return self._get(), {"is_success": False}

    def step(self, action):
        self.t += 1
        done = self.t >= len(self.obs)
        return self._get(), 0.0, done, False, {"is_success": done}


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(3)
    pairs = planted_task(rng, pairs=60, noise=0.02)
    lib = build_library([(p[0], p[1]) for p in pairs[:20]], [True] * 20, (0, 1, 2), ())
    lib = calibrate_threshold(lib, [(p[0], p[1]) for p in pairs[20:40]], alpha=0.1)
    return lib, pairs[40:]


def _play(env, act, seed):
    env.reset(seed=seed)
    infos = []
    for a in act:
        *_, terminated, truncated, info = env.step(a)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def test_scores_through_the_env_equal_episode_scores_and_traces_are_written(setup, tmp_path):
    lib, pairs = setup
    obs_f, act_f = pairs[0][2], pairs[0][3]
    env = MonitoredEnv(Replay(obs_f), lib, ("a", "b"), record_dir=tmp_path)
    infos = _play(env, act_f, seed=11)
    offline = episode_scores(lib, obs_f, act_f)
    assert np.array_equal([i["monitor_score"] for i in infos], offline["score"])
    trace = json.loads((tmp_path / "episode_11.json").read_text())
    assert trace["alarm_step"] == offline["alarm"] is not None and not trace["stopped"]
    assert trace["steps"] == len(obs_f) and trace["success"] is True


def test_stop_on_alarm_ends_the_episode_as_a_predicted_failure(setup, tmp_path):
    lib, pairs = setup
    obs_f, act_f = pairs[1][2], pairs[1][3]
    alarm = episode_scores(lib, obs_f, act_f)["alarm"]
    assert alarm is not None
    env = MonitoredEnv(Replay(obs_f), lib, ("a", "b"), stop_on_alarm=True, record_dir=tmp_path)
    infos = _play(env, act_f, seed=None)
    assert len(infos) == alarm + 1 and infos[-1]["monitor_stopped"] and infos[-1]["is_success"] is False
    trace = json.loads((tmp_path / "episode_n0.json").read_text())
    assert trace["stopped"] and trace["steps"] == alarm + 1 and not trace["success"]
    assert env.env.t == alarm  # the alarming action was never executed
