"""The monitor inside any gymnasium env: `MonitoredEnv(env, library, obs_keys)` watches every step (the
observation the policy acted on and the action it chose, before the env executes it), adds the score to `info`,
and with `stop_on_alarm` ends the episode at the first alarm (S over its threshold, or the stall term over its own) instead of executing the action (terminated,
`info["is_success"]` False, `info["monitor_stopped"]` True: a predicted failure). Each episode's trace (per-step
scores S and stall terms d, the alarm step, stopped, success, both thresholds) is written to `record_dir/episode_<seed or n>.json` when it ends, so
lerobot-eval's vectorized (also async, one process per env) rollouts record every episode.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

from lerobot_fork.core.monitor import Library, Monitor


class MonitoredEnv(gym.Wrapper):
    def __init__(self, env: gym.Env, library: Library, obs_keys, *, stop_on_alarm: bool = False,
                 record_dir: str | Path | None = None):
        super().__init__(env)
        self.monitor = Monitor(library)
        self.obs_keys = tuple(obs_keys)  # env observation keys, concatenated in the library's column order
        self.stop_on_alarm = stop_on_alarm
        self.record_dir = None if record_dir is None else Path(record_dir)
        self._obs, self._trace, self._episodes = None, None, 0

    def _vector(self, obs) -> np.ndarray:
        return np.concatenate([np.asarray(obs[k], np.float64).reshape(-1) for k in self.obs_keys])

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        self.monitor.reset(self._vector(obs))
        self._trace = {"seed": seed, "episode": self._episodes, "score": [], "stall": [], "alarm_step": None}
        self._episodes += 1
        return obs, info

    def step(self, action):
        score, alarm = self.monitor.step(self._vector(self._obs), np.asarray(action).reshape(-1))
        trace = self._trace
        trace["score"].append(score)
        trace["stall"].append(self.monitor.stall)
        if alarm and trace["alarm_step"] is None:
            trace["alarm_step"] = len(trace["score"]) - 1
        if alarm and self.stop_on_alarm:
            info = {"is_success": False, "monitor_stopped": True, "monitor_score": score, "monitor_alarm": True}
            self._finish(stopped=True, success=False)
            return self._obs, 0.0, True, False, info
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "monitor_score": score, "monitor_alarm": alarm, "monitor_stopped": False}
        self._obs = obs
        if terminated or truncated:
            self._finish(stopped=False, success=bool(info.get("is_success", False)))
        return obs, reward, terminated, truncated, info

    def _finish(self, *, stopped: bool, success: bool) -> None:
        trace = {**self._trace, "stopped": stopped, "success": success, "steps": len(self._trace["score"]),
                 "threshold": self.monitor.library.threshold,
                 "stall_threshold": self.monitor.library.stall_threshold}
        if self.record_dir is None:
            return
        self.record_dir.mkdir(parents=True, exist_ok=True)
        key = trace["seed"] if trace["seed"] is not None else "n" + str(trace["episode"])
        name = f"episode_{key}.json"
        tmp = self.record_dir / f".{name}.{os.getpid()}"
        tmp.write_text(json.dumps(trace))
        os.replace(tmp, self.record_dir / name)
