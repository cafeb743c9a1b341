"""The per-episode arrays the miner sees: observations in the chosen space (state, latent, hybrid) and actions,
with quaternion blocks made sign-continuous in state space where the dataset's adapter declares them."""

from __future__ import annotations

from lerobot_fork.core.quaternions import continuous_quaternions


def quaternion_columns(dataset, sidecar: dict) -> list[int]:
    """Start columns of quaternion blocks in concat(observation.state, observation.environment_state), from the
    adapter spec named in the sidecar (its `quaternions`) and the features' column names `<key>_<index>`."""
    from lerobot_fork.datasets.adapter_spec import load_adapter_spec
    from lerobot_fork.errors import ForkError
    from lerobot_fork.latent.observation_space import state_keys

    try:
        spec = load_adapter_spec(sidecar["source"]["adapter"])
    except ForkError:
        return []  # an adapter this install does not know: no declared quaternions
    starts, offset = [], 0
    for feature in state_keys(dataset):
        names = list(dataset.meta.features[feature].get("names") or [])
        for key, blocks in (spec.quaternions or {}).items():
            for b in blocks:
                if f"{key}_{b}" in names and f"{key}_{b + 3}" in names:
                    starts.append(offset + names.index(f"{key}_{b}"))
        offset += dataset.meta.features[feature]["shape"][0]
    return sorted(starts)


def mining_arrays(dataset, sidecar: dict, *, space="state", encoder=None, encoder_weights=None, cameras=None,
                  device="cpu", quaternion_continuity=True, progress=True):
    """-> ({episode: obs [T, D]}, {episode: actions [T, A]}) for every episode of `dataset`."""
    from lerobot_fork.latent.observation_space import episode_actions, episode_observations

    obs = episode_observations(dataset, episode_indices=None, space=space, encoder=encoder,
                               encoder_weights=encoder_weights, cameras=cameras, device=device, progress=progress)
    act = episode_actions(dataset, list(range(dataset.meta.total_episodes)))
    if quaternion_continuity and space == "state":
        starts = quaternion_columns(dataset, sidecar)
        if starts:
            obs = {e: continuous_quaternions(o, starts) for e, o in obs.items()}
    return obs, act
