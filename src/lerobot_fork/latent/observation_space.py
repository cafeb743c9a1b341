"""Per-episode observation arrays for the miner: the space in which d_o and d_+ are measured (d_a always
uses the action chunks).

- "state": concat(observation.state, observation.environment_state) as stored (the default).
- "latent": frozen-encoder latents of the chosen cameras, concatenated in the order given; each camera's
  latents are L2-normalized per frame if asked (so every camera weighs the same). Read from, or written
  to, the latent cache beside the dataset.
- "hybrid": the state block and the latent block, each centered and divided by its RMS deviation (the
  square root of the mean squared distance of its frames to its mean, over the asked episodes), then
  weighted by sqrt(1 - latent_weight) and sqrt(latent_weight). So each block has mean squared norm
  (1 - w) resp. w and neither dominates by its dimension or units. Within a block the geometry is left as
  it is: per-dimension z-scoring would blow up the near-constant dimensions of a frozen encoder into
  noise, and the state block keeps the same geometry as space="state". The miner is invariant to a common
  scale of the observations (sigma_o, m_+, mad_+ and the gates are relative), so only the ratio matters.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError
from lerobot_fork.latent.cache import LatentCache, dataset_fingerprint, latent_cache_key
from lerobot_fork.latent.encode import check_cameras, encode_camera, episode_rows
from lerobot_fork.latent.encoders import FrozenEncoder, get_encoder

SPACES = ("state", "latent", "hybrid")


def open_dataset(dataset_or_root, repo_id: str | None = None):
    """A LeRobotDataset as given, or loaded from a local root (offline; repo_id is only a label then)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if isinstance(dataset_or_root, LeRobotDataset):
        return dataset_or_root
    root = Path(dataset_or_root)
    if not (root / "meta" / "info.json").is_file():
        raise ForkError("not a LeRobot dataset root (no meta/info.json)", file=str(root))
    from lerobot_fork.datasets.source import video_backend

    try:
        return LeRobotDataset(repo_id or f"local/{root.name}", root=root, video_backend=video_backend())
    except Exception as err:  # noqa: BLE001 - any load failure is bad input named by its root
        raise ForkError(f"cannot load the LeRobot dataset ({type(err).__name__}: {err})", file=str(root)) from None


def state_keys(dataset) -> list[str]:
    from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

    keys = [k for k in (OBS_STATE, OBS_ENV_STATE) if k in dataset.features]
    if not keys:
        raise ForkError(f"the dataset has neither {OBS_STATE} nor {OBS_ENV_STATE}",
                        file=str(Path(dataset.root) / "meta/info.json"))
    return keys


def episode_columns(dataset, episodes: Sequence[int], keys: Sequence[str]) -> dict[int, np.ndarray]:
    """episode -> concat of the low-dim columns `keys` [T, sum D_k] float64."""
    missing = [k for k in keys if k not in dataset.features]
    if missing:
        raise ForkError("no such feature in the dataset", key=missing[0], file=str(Path(dataset.root) / "meta/info.json"))
    columns = dataset.hf_dataset.select_columns(list(keys)).with_format("numpy")
    out = {}
    for ep in episodes:
        start, stop = episode_rows(dataset, ep)
        rows = columns[start:stop]
        parts = [np.asarray(rows[k], dtype=np.float64).reshape(stop - start, -1) for k in keys]  # [T, D_k]
        out[int(ep)] = np.concatenate(parts, axis=1)
    return out


def state_observations(dataset, episodes: Sequence[int]) -> dict[int, np.ndarray]:
    """episode -> concat(observation.state, observation.environment_state) [T, D] float64."""
    return episode_columns(dataset, episodes, state_keys(dataset))


def episode_actions(dataset, episodes: Sequence[int]) -> dict[int, np.ndarray]:
    """episode -> actions [T, A] float64 (for d_a)."""
    from lerobot.utils.constants import ACTION

    return episode_columns(dataset, episodes, [ACTION])


def _as_cache(cache, root) -> LatentCache | None:
    if cache is True:
        return LatentCache.beside(root)
    if cache is False or cache is None:
        return None
    return cache if isinstance(cache, LatentCache) else LatentCache(cache)


def latent_observations(dataset, episodes: Sequence[int], encoder: FrozenEncoder, *, cameras=None,
                        batch_size: int = 64, l2_normalize: bool = True, cache=True,
                        progress: bool = True, encode=None) -> dict[int, np.ndarray]:
    """episode -> latents of the cameras, concatenated [T, K * Z] float32. `cache`: True (beside the
    dataset), False, or a directory / LatentCache. Prints encoding throughput (frames/s) when progress.
    encode: None (here, with `encoder`) or `encode(episodes, camera, batch_size, l2_normalize) -> {episode:
    [T, Z]}` doing the same elsewhere (`curation.stream.engine_encoder`: on a Ray cluster's workers; `encoder`
    then only names the cache entry)."""
    episodes = list(dict.fromkeys(int(ep) for ep in episodes))
    cameras = check_cameras(dataset, cameras)
    store = _as_cache(cache, dataset.root)
    fingerprint = dataset_fingerprint(dataset.root) if store is not None else None
    per_camera = []
    for cam in cameras:
        found: dict[int, np.ndarray] = {}
        if store is not None:
            key, identity = latent_cache_key(encoder.spec, cam, l2_normalize, fingerprint)
            found = store.load(key, episodes)
        missing = [ep for ep in episodes if ep not in found]
        if found and progress:
            print(f"latents {cam}: {len(found)} episode(s) from cache {store.entry_paths(key)[0]}", file=sys.stderr)
        if missing:
            if encode is None:
                encoded = encode_camera(dataset, encoder, missing, cam, batch_size=batch_size,
                                        l2_normalize=l2_normalize, progress=progress)
                if progress:
                    print(f"latents {cam}: encoded {encoded.images} frames with {encoder.spec.name} on "
                          f"{encoder.device} in {encoded.seconds:.2f} s ({encoded.images_per_second:.1f} frames/s)",
                          file=sys.stderr)
                new = encoded.latents
            else:
                new = encode(missing, cam, batch_size, l2_normalize)
            found.update(new)
            if store is not None:
                try:
                    store.store(key, identity, new, dataset_root=dataset.root)
                except OSError as err:
                    warnings.warn(f"latents not cached in {store.directory} ({err})", stacklevel=2)
        per_camera.append(found)
    return {ep: np.concatenate([block[ep] for block in per_camera], axis=1) for ep in episodes}


def scale_blocks(blocks: Sequence[dict[int, np.ndarray]], weights: Sequence[float]) -> dict[int, np.ndarray]:
    """Concatenate per-episode blocks [T, D_b] after centering each block and dividing it by its RMS
    deviation over all frames, times sqrt(weight): block b then has mean squared norm weight_b.

    >>> a = {0: np.array([[0.0], [2.0]])}; b = {0: np.array([[0.0, 0.0], [300.0, 400.0]])}
    >>> scale_blocks([a, b], [0.5, 0.5])[0].round(3).tolist()
    [[-0.707, -0.424, -0.566], [0.707, 0.424, 0.566]]
    """
    episodes = list(blocks[0])
    scaled = []
    for block, weight in zip(blocks, weights, strict=True):
        frames = np.concatenate([np.asarray(block[ep], dtype=np.float64) for ep in episodes])  # [N, D_b]
        mean = frames.mean(axis=0)
        rms = float(np.sqrt(np.mean(np.sum((frames - mean) ** 2, axis=1))))
        factor = np.sqrt(weight) / rms if rms > 0 else 0.0
        scaled.append({ep: (np.asarray(block[ep], dtype=np.float64) - mean) * factor for ep in episodes})
    return {ep: np.concatenate([s[ep] for s in scaled], axis=1) for ep in episodes}


def episode_observations(dataset_or_root, repo_id: str | None = None, episode_indices: Sequence[int] | None = None,
                         *, space: str = "state", encoder: str | FrozenEncoder | None = None,
                         cameras: Sequence[str] | None = None, device: str = "cpu", batch_size: int = 64,
                         l2_normalize: bool = True, cache=True, encoder_weights: str | Path | None = None,
                         seed: int = 0, image_size: int | None = None, latent_weight: float = 0.5,
                         progress: bool = True, encode=None) -> dict[int, np.ndarray]:
    """Per-episode observations [T, D] for mining, in `space` "state" | "latent" | "hybrid".

    dataset_or_root: a LeRobotDataset or its local root. episode_indices: None = all episodes.
    encoder: a registry name (see `lerobot_fork.latent.list_encoders`) or a FrozenEncoder; needed for
    "latent" and "hybrid", built with encoder_weights, device, seed and image_size. cameras: camera keys
    (None = all). cache: True (beside the dataset), False, or a cache directory. latent_weight: share of the
    latent block in "hybrid" (0.5 = equal). encode: where the frames missing from the cache are encoded
    (see `latent_observations`).
    """
    if space not in SPACES:
        raise ForkError(f"space must be one of {SPACES}, got {space!r}")
    if not 0.0 <= latent_weight <= 1.0:
        raise ForkError(f"latent_weight must be in [0, 1], got {latent_weight}")
    dataset = open_dataset(dataset_or_root, repo_id)
    dataset.meta.ensure_readable()
    episodes = list(range(dataset.meta.total_episodes)) if episode_indices is None else [int(e) for e in episode_indices]
    if space == "state":
        return state_observations(dataset, episodes)
    if encoder is None:
        raise ForkError(f"space={space!r} needs an encoder (e.g. 'random_conv', 'resnet18')")
    if isinstance(encoder, str):
        encoder = get_encoder(encoder, weights=encoder_weights, device=device, seed=seed, image_size=image_size)
    latents = latent_observations(dataset, episodes, encoder, cameras=cameras, batch_size=batch_size,
                                  l2_normalize=l2_normalize, cache=cache, progress=progress, encode=encode)
    if space == "latent":
        return latents
    return scale_blocks([state_observations(dataset, episodes), latents], [1.0 - latent_weight, latent_weight])
