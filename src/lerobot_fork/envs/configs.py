"""LeRobot `EnvConfig` for the robosuite Can env: `lerobot-eval --env.type=robosuite_can`."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.envs.robosuite_can_env import ENV_STATE_DIM, STATE_DIM, RobosuiteCanEnv, load_env_args
from lerobot_fork.sim.robosuite_can import ACTION_DIM, CONTROL_FREQ, DEFAULT_HORIZON


@EnvConfig.register_subclass("robosuite_can")
@dataclass
class RobosuiteCanEnvConfig(EnvConfig):
    """robosuite PickPlaceCan (Panda, OSC_POSE) with the LeRobot dataset's low-dim observations."""

    task: str | None = "PickPlaceCan"
    fps: int = CONTROL_FREQ
    # Steps before truncation (robomimic's Can rollout horizon).
    episode_length: int = DEFAULT_HORIZON
    # Where to read robomimic env_args: a LeRobot dataset root (meta/lerobot_fork.json), a sidecar or env_args
    # JSON, or a RoboMimic HDF5. None: lerobot_fork.sim.robosuite_can.default_env_args().
    env_args_path: str | None = None
    # End the episode as soon as the task succeeds (robomimic's terminate_on_success).
    terminate_on_success: bool = True
    # After each step, recompute observations from the simulator state (RoboMimic dataset convention)
    # instead of using robosuite's step observations (robomimic's rollout convention; a few mm apart).
    recompute_obs: bool = False
    # Camera for videos (e.g. "agentview"); rendering costs ~10x the physics. None: black 16x16 frames.
    render_camera: str | None = None
    # Rendered frame size (square) when render_camera is set.
    render_size: int = 128
    # Std (radians) of a seeded perturbation of each arm joint at a seeded reset: starts outside the
    # demonstrations' (robosuite's own init noise is 0.02). 0: robosuite's start.
    init_perturbation: float = 0.0
    # Runtime fork monitor (lerobot_fork.monitor): a library folder (`lerobot-fork monitor-build`); None: off.
    # `lerobot-fork eval --monitor.library=DIR` sets it.
    monitor_library: str | None = None
    # False-alarm rate of the monitor's threshold (None: the library's).
    monitor_alpha: float | None = None
    # End an episode at the monitor's first alarm (reported as stopped: a predicted failure).
    monitor_stop_on_alarm: bool = False
    # Where each episode's monitor trace is written (episode_<seed>.json); None: not written.
    monitor_record_dir: str | None = None
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIM,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
    )

    def __post_init__(self):
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")

    @property
    def gym_kwargs(self) -> dict:
        """Keyword arguments of `RobosuiteCanEnv` (env_args read from `env_args_path`)."""
        return {
            "env_args": load_env_args(self.env_args_path) if self.env_args_path else None,
            "horizon": self.episode_length,
            "terminate_on_success": self.terminate_on_success,
            "recompute_obs": self.recompute_obs,
            "render_camera": self.render_camera,
            "render_size": self.render_size,
            "init_perturbation": self.init_perturbation,
        }

    def make_env(self) -> gym.Env:
        """One env, no vectorisation (wrapped in the monitor when `monitor_library` is set)."""
        env = RobosuiteCanEnv(**self.gym_kwargs)
        if self.monitor_library is None:
            return env
        from lerobot_fork.core.monitor import with_alpha
        from lerobot_fork.monitor.gym_wrapper import MonitoredEnv
        from lerobot_fork.monitor.library_io import load_library, observation_keys

        library = load_library(self.monitor_library)
        if self.monitor_alpha is not None:
            library = with_alpha(library, self.monitor_alpha)
        return MonitoredEnv(env, library, observation_keys(self.monitor_library, self.features_map),
                            stop_on_alarm=self.monitor_stop_on_alarm, record_dir=self.monitor_record_dir)

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{"robosuite_can": {0: VectorEnv}}: AsyncVectorEnv (a process per env) if asked and n_envs > 1.

        Sub-envs freeze after their episode ends (lerobot's FreezeAfterEpisodeEnd), so a finished env is not
        auto-reset and re-simulated while the others run on.
        """
        from lerobot.envs.utils import freeze_after_episode_end

        factory = freeze_after_episode_end(self.make_env)
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(
                [factory] * n_envs, context="forkserver", autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
            )
        else:
            vec = gym.vector.SyncVectorEnv(
                [factory] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
            )
        return {self.type: {0: vec}}
