"""Evaluation envs of lerobot-fork. Importing this package registers the LeRobot env type `robosuite_can`
(`lerobot-eval --env.discover_packages_path=lerobot_fork.envs --env.type=robosuite_can`)."""

from .configs import RobosuiteCanEnvConfig
from .robosuite_can_env import RobosuiteCanEnv, dataset_observation, load_env_args

__all__ = ["RobosuiteCanEnv", "RobosuiteCanEnvConfig", "dataset_observation", "load_env_args"]
