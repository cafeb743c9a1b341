"""Latent observation spaces for fork mining: frozen image encoders, batch encoding of a LeRobotDataset's
cameras, a latent cache beside the dataset, and the per-episode observation arrays the miner consumes
(`episode_observations(..., space="state" | "latent" | "hybrid")`)."""

from lerobot_fork.latent.cache import LatentCache, dataset_fingerprint, latent_cache_key
from lerobot_fork.latent.encode import EncodedCamera, encode_camera, iter_episode_frames
from lerobot_fork.latent.encoders import (
    ENCODERS,
    EncoderSpec,
    FrozenEncoder,
    Preprocessing,
    get_encoder,
    list_encoders,
)
from lerobot_fork.latent.observation_space import (
    SPACES,
    episode_actions,
    episode_observations,
    latent_observations,
    open_dataset,
    scale_blocks,
    state_observations,
)

__all__ = [
    "ENCODERS",
    "SPACES",
    "EncodedCamera",
    "EncoderSpec",
    "FrozenEncoder",
    "LatentCache",
    "Preprocessing",
    "dataset_fingerprint",
    "encode_camera",
    "episode_actions",
    "episode_observations",
    "get_encoder",
    "iter_episode_frames",
    "latent_cache_key",
    "latent_observations",
    "list_encoders",
    "open_dataset",
    "scale_blocks",
    "state_observations",
]
