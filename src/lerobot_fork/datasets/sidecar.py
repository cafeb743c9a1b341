"""The per-episode sidecar `meta/lerobot_fork.json` (lerobot drops unknown info.json keys on load).

    {"format": "lerobot_fork.sidecar/1",
     "source": {"file": str, "sha256": str, "env_args": dict, "adapter": str},
     "episodes": [{"episode_index": int, "source_demo": str, "success": bool, "return": float,
                   "masks": [str], "init_state": [float], "model_file": str, "pair_id": int | null,
                   "role": "success" | "failure", "true_fork": int | null, "failure_mode": str | null,
                   "command_fork": int | null (optional: sidecars from before it existed lack it)}, ...],
     "warnings": [str] (optional: the converter's one-line warnings, dtype casts and implausible values)}

Episodes are listed in episode_index order, 0..N-1, one per dataset episode.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

from lerobot_fork.errors import ForkError

SIDECAR_FORMAT = "lerobot_fork.sidecar/1"
SIDECAR_PATH = "meta/lerobot_fork.json"

_SOURCE_FIELDS = {"file": str, "sha256": str, "env_args": dict, "adapter": str}
_EPISODE_FIELDS = {  # field -> (types, may be null)
    "episode_index": (int, False),
    "source_demo": (str, False),
    "success": (bool, False),
    "return": ((int, float), False),
    "masks": (list, False),
    "init_state": (list, False),
    "model_file": (str, False),
    "pair_id": (int, True),
    "role": (str, False),
    "true_fork": (int, True),
    "failure_mode": (str, True),
}
_OPTIONAL_EPISODE_FIELDS = {"command_fork": (int, True)}  # absent in sidecars written before it existed


def write_sidecar(root: Path, sidecar: dict) -> Path:
    """Validate `sidecar` and write it to `root/meta/lerobot_fork.json` (atomically); return the path."""
    path = Path(root) / SIDECAR_PATH
    validate_sidecar(sidecar, where=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with partial.open("w") as f:  # written as encoded: dumps with indent holds every piece of it first
        json.dump(sidecar, f, indent=1, allow_nan=False)
    os.replace(partial, path)
    return path


def read_sidecar(root: Path) -> dict:
    """Read and validate the sidecar of the dataset at `root`."""
    path = Path(root) / SIDECAR_PATH
    try:
        sidecar = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise ForkError(
            "no lerobot-fork sidecar; was this dataset made by `lerobot-fork convert`?", file=path
        ) from err
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ForkError(f"cannot read sidecar: {err}", file=path) from err
    validate_sidecar(sidecar, where=path)
    return sidecar


def episode_table(root: Path) -> list[dict]:
    """The sidecar's per-episode records of the dataset at `root`, in episode_index order."""
    return read_sidecar(root)["episodes"]


def validate_sidecar(sidecar: dict, *, where: Path | str = SIDECAR_PATH) -> None:
    """Raise ForkError naming `where`, the episode and the key for the first thing that is wrong."""
    if not isinstance(sidecar, dict):
        raise ForkError("sidecar must be a JSON object", file=where)
    if sidecar.get("format") != SIDECAR_FORMAT:
        raise ForkError(
            f"format must be {SIDECAR_FORMAT!r}, found {sidecar.get('format')!r}", file=where, key="format"
        )
    source = sidecar.get("source")
    if not isinstance(source, dict):
        raise ForkError("missing or not an object", file=where, key="source")
    for field, kind in _SOURCE_FIELDS.items():
        if not isinstance(source.get(field), kind):
            raise ForkError(f"expected {kind.__name__}", file=where, key=f"source.{field}")
    episodes = sidecar.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise ForkError("missing or empty list", file=where, key="episodes")
    for position, episode in enumerate(episodes):
        _validate_episode(episode, position, where)
    warnings = sidecar.get("warnings", [])
    if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
        raise ForkError("expected a list of strings", file=where, key="warnings")


def file_sha256(path: Path, chunk_bytes: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk_bytes):
            digest.update(block)
    return digest.hexdigest()


def _validate_episode(episode, position: int, where) -> None:
    if not isinstance(episode, dict):
        raise ForkError("episode record must be an object", file=where, episode=position)
    for field, (kind, nullable) in (_EPISODE_FIELDS | _OPTIONAL_EPISODE_FIELDS).items():
        if field not in episode:
            if field in _OPTIONAL_EPISODE_FIELDS:
                continue
            raise ForkError("missing field", file=where, episode=position, key=field)
        value = episode[field]
        if value is None and nullable:
            continue
        is_bool = isinstance(value, bool)
        if not isinstance(value, kind) or (is_bool and kind is not bool):
            raise ForkError(f"unexpected value {value!r}", file=where, episode=position, key=field)
    if episode["episode_index"] != position:
        raise ForkError(
            f"episode_index {episode['episode_index']} at position {position}",
            file=where,
            episode=position,
            key="episode_index",
        )
    if episode["role"] not in ("success", "failure"):
        raise ForkError(
            f"role must be 'success' or 'failure', found {episode['role']!r}",
            file=where,
            episode=position,
            key="role",
        )
    if not all(isinstance(m, str) for m in episode["masks"]):
        raise ForkError("masks must be strings", file=where, episode=position, key="masks")
    state = episode["init_state"]
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in state):
        raise ForkError("init_state must be finite numbers", file=where, episode=position, key="init_state")
    if not math.isfinite(episode["return"]):
        raise ForkError("return must be finite", file=where, episode=position, key="return")
