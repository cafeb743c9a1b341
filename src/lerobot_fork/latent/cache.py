"""The latent cache: per-episode latents of one camera, stored beside the dataset so that re-mining does not
re-encode.

Layout: `<dataset root>/latents/<key>.npz` (arrays "episode_<index>", float32 [T, Z]) and `<key>.json` (the
manifest: what the key was made from, the episodes held, Z). The key is the sha256 of the encoder identity
(name, weights sha256, preprocessing, output size), the camera key, the L2 flag and the dataset fingerprint;
any change gives a new key, so a stale entry is never read. When an entry is written, the entries of the
same dataset root whose fingerprint no longer matches are removed (a directory shared by several datasets
keeps theirs). Files are written to a temporary name and renamed into
place; the dataset's own files (data/, videos/, meta/) are never touched.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from lerobot_fork.latent.encoders import EncoderSpec

CACHE_DIRNAME = "latents"
FORMAT_VERSION = 1


def dataset_fingerprint(root: str | Path) -> str:
    """sha256 over meta/info.json and meta/episodes/* (contents) and the data/ and videos/ files (relative
    path, size, mtime). Cheap on large datasets; copying or rewriting the data changes it."""
    root = Path(root)
    digest = hashlib.sha256()
    info = root / "meta" / "info.json"
    digest.update(info.read_bytes() if info.is_file() else b"no info.json")
    for sub, by_content in (("meta/episodes", True), ("data", False), ("videos", False)):
        base = root / sub
        if not base.is_dir():
            continue
        for path in sorted(p for p in base.rglob("*") if p.is_file()):
            rel = path.relative_to(root).as_posix()
            if by_content:
                digest.update(f"{rel}:".encode() + path.read_bytes())
            else:
                st = path.stat()
                digest.update(f"{rel}:{st.st_size}:{st.st_mtime_ns};".encode())
    return digest.hexdigest()


def latent_cache_key(spec: EncoderSpec, camera: str, l2_normalize: bool, fingerprint: str) -> tuple[str, dict]:
    """(key, identity): the key is the sha256 of the identity's canonical JSON."""
    identity = {
        "format": FORMAT_VERSION,
        "encoder": spec.identity(),
        "camera": camera,
        "l2_normalize": bool(l2_normalize),
        "dataset_fingerprint": fingerprint,
    }
    blob = json.dumps(identity, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest(), identity


def _episode_name(episode: int) -> str:
    return f"episode_{int(episode)}"


class LatentCache:
    """A directory of cache entries. `load` returns the cached subset of the asked episodes; `store` merges
    new episodes into an entry."""

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)

    @classmethod
    def beside(cls, dataset_root: str | Path) -> LatentCache:
        return cls(Path(dataset_root) / CACHE_DIRNAME)

    def entry_paths(self, key: str) -> tuple[Path, Path]:
        return self.directory / f"{key}.npz", self.directory / f"{key}.json"

    def manifest(self, key: str) -> dict | None:
        _, meta_path = self.entry_paths(key)
        try:
            return json.loads(meta_path.read_text())
        except (OSError, ValueError):
            return None

    def load(self, key: str, episodes) -> dict[int, np.ndarray]:
        """Cached latents [T, Z] of those of `episodes` the entry holds (maybe none). An unreadable entry
        counts as a miss (with a warning) and is overwritten by the next store."""
        npz_path, _ = self.entry_paths(key)
        manifest = self.manifest(key)
        if manifest is None or not npz_path.is_file():
            return {}
        held = set(manifest.get("episodes", []))
        found: dict[int, np.ndarray] = {}
        try:
            with np.load(npz_path) as npz:
                for ep in episodes:
                    if int(ep) in held:
                        found[int(ep)] = npz[_episode_name(ep)]
        except (OSError, ValueError, KeyError) as err:
            warnings.warn(f"latent cache entry {npz_path} is unreadable ({err}); re-encoding", stacklevel=2)
            return {}
        return found

    def store(self, key: str, identity: dict, latents: dict[int, np.ndarray],
              dataset_root: str | Path | None = None) -> Path:
        """Merge `latents` (episode -> [T, Z]) into entry `key`, atomically; returns the .npz path. With
        `dataset_root`, entries of that same root made from another state of its data are then removed."""
        self.directory.mkdir(parents=True, exist_ok=True)
        npz_path, meta_path = self.entry_paths(key)
        old = self.manifest(key)
        merged = self.load(key, old.get("episodes", [])) if old else {}
        merged.update({int(ep): np.asarray(z, dtype=np.float32) for ep, z in latents.items()})
        dims = {z.shape[1] for z in merged.values()}
        manifest = {
            **identity,
            "key": key,
            "episodes": sorted(merged),
            "frames": int(sum(len(z) for z in merged.values())),
            "dim": dims.pop() if len(dims) == 1 else None,
            "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "dataset_root": None if dataset_root is None else str(Path(dataset_root).resolve()),
        }
        _atomic_write(npz_path, lambda f: np.savez(f, **{_episode_name(ep): z for ep, z in merged.items()}))
        _atomic_write(meta_path, lambda f: f.write(json.dumps(manifest, indent=1, sort_keys=True).encode()))
        if dataset_root is not None:
            self.prune_stale(manifest["dataset_root"], identity["dataset_fingerprint"])
        return npz_path

    def prune_stale(self, dataset_root: str | Path, fingerprint: str) -> list[Path]:
        """Remove the entries of `dataset_root` made from another state of its data (they can never be hit
        again). Entries of other datasets sharing the directory are left alone."""
        root = str(Path(dataset_root).resolve())
        removed = []
        for meta_path in self.directory.glob("*.json"):
            manifest = self.manifest(meta_path.stem)
            if manifest is None or manifest.get("dataset_root") != root:
                continue
            if manifest.get("dataset_fingerprint") == fingerprint:
                continue
            for path in self.entry_paths(meta_path.stem):
                path.unlink(missing_ok=True)
                removed.append(path)
        return removed


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
