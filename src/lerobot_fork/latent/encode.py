"""Batch encoding of a LeRobotDataset's camera frames into per-episode latents.

Frames are read a whole episode range at a time: image features from the dataset's parquet columns (as
lerobot returns them, float CHW in [0, 1]), video features by decoding the episode's timestamps with
lerobot's decoder. Batches of `batch_size` frames run through a `FrozenEncoder`, across episode bounds.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from lerobot_fork.errors import ForkError
from lerobot_fork.latent.encoders import FrozenEncoder


@dataclass(frozen=True)
class EncodedCamera:
    """Latents of one camera, with what it cost."""

    camera: str
    latents: dict[int, np.ndarray]  # episode -> [T, Z] float32
    images: int  # frames encoded
    seconds: float  # wall time of reading + encoding

    @property
    def images_per_second(self) -> float:
        return self.images / self.seconds if self.seconds > 0 else float("inf")


def check_cameras(dataset, cameras: Sequence[str] | None) -> list[str]:
    """The camera keys to encode: those asked (validated), else all of the dataset's, in its order."""
    known = list(dataset.meta.camera_keys)
    if cameras is None or len(cameras) == 0:
        if not known:
            raise ForkError("the dataset has no image or video feature to encode", file=str(dataset.root / "meta/info.json"))
        return known
    for cam in cameras:
        if cam not in known:
            raise ForkError(f"not an image or video feature of the dataset (known: {known})", key=cam,
                            file=str(dataset.root / "meta/info.json"))
    return list(cameras)


def episode_rows(dataset, episode: int) -> tuple[int, int]:
    """[start, stop) rows of `episode` in `dataset.hf_dataset` (episode-filtered datasets included)."""
    meta = dataset.meta
    meta.ensure_readable()
    if not 0 <= int(episode) < meta.total_episodes:
        raise ForkError(f"no such episode (the dataset has {meta.total_episodes})", episode=episode, file=str(dataset.root))
    ep = meta.episodes[int(episode)]
    start, stop = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    mapping = dataset.absolute_to_relative_idx
    if mapping is not None:
        if start not in mapping:
            raise ForkError("episode not loaded by this LeRobotDataset (see its episodes=...)", episode=episode)
        start, stop = mapping[start], mapping[start] + (stop - start)
    return start, stop


def iter_episode_frames(dataset, episode: int, camera: str, chunk: int) -> Iterator[torch.Tensor]:
    """Frames of one episode and camera, in order, `chunk` at a time: float [b, C, H, W] in [0, 1]."""
    start, stop = episode_rows(dataset, episode)
    if camera in dataset.meta.video_keys:
        yield from _iter_video_frames(dataset, episode, camera, start, stop, chunk)
        return
    column = dataset.hf_dataset.select_columns([camera])
    for a in range(start, stop, chunk):
        frames = column[a : min(a + chunk, stop)][camera]  # list of [C, H, W] float tensors
        yield torch.stack(frames)


def _iter_video_frames(dataset, episode, camera, start, stop, chunk) -> Iterator[torch.Tensor]:
    from lerobot.datasets.video_utils import decode_video_frames

    meta = dataset.meta
    timestamps = dataset.hf_dataset.select_columns(["timestamp"]).with_format("numpy")[start:stop]["timestamp"]
    offset = float(meta.episodes[int(episode)][f"videos/{camera}/from_timestamp"])
    path = dataset.root / meta.get_video_file_path(int(episode), camera)
    backend = getattr(dataset, "_video_backend", None)
    for a in range(0, len(timestamps), chunk):
        query = [offset + float(t) for t in timestamps[a : a + chunk]]
        try:
            frames = decode_video_frames(path, query, dataset.tolerance_s, backend)  # [b, C, H, W] float
        except Exception as err:  # noqa: BLE001 - a decode failure is bad input, named by file and episode
            raise ForkError(f"cannot decode frames ({type(err).__name__}: {err})", file=str(path),
                            episode=episode, key=camera) from None
        yield frames.reshape(len(query), *frames.shape[-3:])


def l2_normalize_rows(z: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """[T, Z] -> [T, Z] with unit rows (zero rows stay zero)."""
    return z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), eps)


def encode_camera(dataset, encoder: FrozenEncoder, episodes: Sequence[int], camera: str, *, batch_size: int = 64,
                  l2_normalize: bool = True, progress: bool = True) -> EncodedCamera:
    """Encode every frame of `camera` in `episodes`: episode -> latents [T, Z] (rows L2-normalized if asked).
    Batches span episode bounds; a tqdm bar counts frames."""
    if batch_size < 1:
        raise ForkError(f"batch_size must be >= 1, got {batch_size}")
    episodes = list(dict.fromkeys(int(ep) for ep in episodes))
    lengths = {}
    for ep in episodes:
        first, stop = episode_rows(dataset, ep)
        lengths[ep] = stop - first
    parts: dict[int, list[np.ndarray]] = {ep: [] for ep in episodes}
    buffered: list[torch.Tensor] = []  # frames [b, C, H, W] read but not yet encoded
    owners: list[np.ndarray] = []  # [b] episode of each buffered frame
    bar = tqdm(total=sum(lengths.values()), unit="frame", desc=f"encode {camera} ({encoder.spec.name})",
               disable=not progress, file=sys.stderr)
    start = time.perf_counter()

    def encode_buffered(final: bool) -> None:
        # Encode full batches of exactly batch_size frames (and the remainder when final).
        while buffered and (final or sum(len(f) for f in buffered) >= batch_size):
            frames, owner = torch.cat(buffered), np.concatenate(owners)
            take = min(batch_size, len(frames))
            z = encoder.encode(frames[:take])  # [take, Z]
            for ep in dict.fromkeys(owner[:take].tolist()):
                parts[ep].append(z[owner[:take] == ep])
            buffered[:] = [frames[take:]] if take < len(frames) else []
            owners[:] = [owner[take:]] if take < len(frames) else []
            bar.update(take)

    for ep in episodes:
        for frames in iter_episode_frames(dataset, ep, camera, batch_size):
            buffered.append(frames)
            owners.append(np.full(len(frames), ep))
            encode_buffered(final=False)
    encode_buffered(final=True)
    bar.close()
    seconds = time.perf_counter() - start
    latents = {}
    for ep in episodes:
        z = np.concatenate(parts[ep]) if parts[ep] else np.zeros((0, encoder.spec.output_dim), np.float32)
        if len(z) != lengths[ep]:
            raise ForkError(f"decoded {len(z)} frames, the episode has {lengths[ep]}", episode=ep, key=camera)
        latents[ep] = l2_normalize_rows(z) if l2_normalize else z
    return EncodedCamera(camera, latents, sum(lengths.values()), seconds)
