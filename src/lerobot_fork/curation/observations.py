"""The per-episode arrays the miner sees: observations in the chosen space (state, latent, hybrid) and actions,
with quaternion blocks made sign-continuous in state space where the dataset's roles (or adapter) declare them."""

from __future__ import annotations

from pathlib import Path

from lerobot_fork.core.quaternions import continuous_quaternions


def quaternion_columns(dataset, sidecar: dict) -> list[int]:
    """Start columns of quaternion blocks in concat(observation.state, observation.environment_state).

    From `meta/lerobot_fork_roles.json` where the dataset has one (`lerobot-fork convert` writes the adapter spec's
    blocks there, so nothing needs resolving); else, for datasets converted before the roles file existed, from
    the adapter spec the sidecar names (`source.adapter`). An adapter that cannot be resolved is a ForkError: mining
    raw quaternions would compare sign-flipped copies of one orientation as far apart."""
    from lerobot_fork.curation.roles import ROLES_PATH, quaternion_starts, read_roles_file
    from lerobot_fork.datasets.robomimic_convert import spec_roles
    from lerobot_fork.datasets.sidecar import SIDECAR_PATH
    from lerobot_fork.latent.observation_space import state_keys

    root, keys = Path(dataset.root), state_keys(dataset)
    roles = read_roles_file(root)
    if roles is not None and "quaternion_columns" in roles:
        return quaternion_starts(roles["quaternion_columns"], dataset, keys, root / ROLES_PATH)
    spec = sidecar_adapter_spec(root, sidecar)
    refs = spec_roles(dataset.meta.features, spec)["quaternion_columns"]
    return quaternion_starts(refs, dataset, keys, root / SIDECAR_PATH)


def sidecar_adapter_spec(root, sidecar: dict):
    """The AdapterSpec the sidecar of the dataset at `root` names (`source.adapter`: a family or a spec path)."""
    from lerobot_fork.curation.roles import ROLES_PATH
    from lerobot_fork.datasets.adapter_spec import load_adapter_spec
    from lerobot_fork.datasets.sidecar import SIDECAR_PATH
    from lerobot_fork.errors import ForkError

    adapter = sidecar["source"]["adapter"]
    try:
        return load_adapter_spec(adapter)
    except ForkError as err:
        raise ForkError(
            f"adapter {adapter!r} cannot be resolved ({err}), so the quaternion blocks of this dataset are unknown. "
            "Set source.adapter to the path of the spec file it was converted with, convert it again (convert writes "
            f"{ROLES_PATH}), or write {ROLES_PATH} with its quaternion_columns",
            file=Path(root) / SIDECAR_PATH, key="source.adapter") from None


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
