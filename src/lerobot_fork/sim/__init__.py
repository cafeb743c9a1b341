"""Simulation: the robosuite PickPlaceCan env as RoboMimic uses it, a reactive scripted expert with failure
modes, and the paired success/failure demo generator that records the true fork."""

from lerobot_fork.sim.robosuite_can import (
    LOWDIM_KEYS,
    default_env_args,
    is_success,
    lowdim_obs,
    make_can_env,
    reset_to,
    sim_state,
)

__all__ = ["LOWDIM_KEYS", "default_env_args", "is_success", "lowdim_obs", "make_can_env", "reset_to", "sim_state"]
