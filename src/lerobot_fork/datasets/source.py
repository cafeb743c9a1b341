"""Open an input LeRobotDataset the way LeRobot does: by repo id from its local cache (`HF_LEROBOT_HOME`),
downloading through `LeRobotDataset` when online, or from an explicit root; with a video decoder chosen quietly.

lerobot picks its decoder with `get_safe_default_video_backend`, which logs the whole torchcodec load error
(a screenful on machines without FFmpeg's shared libraries) every time a dataset is opened. `video_backend`
makes the same choice (torchcodec when it loads, else pyav) once per process and says it in one line.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from lerobot_fork.errors import ForkError


@functools.cache
def video_backend() -> str:
    """'torchcodec' when it loads here, else 'pyav' (the decoders lerobot itself would choose between)."""
    try:
        import torchcodec  # noqa: F401

        return "torchcodec"
    except Exception:  # noqa: BLE001 - any load failure (no FFmpeg libraries, no wheel) means pyav
        return "pyav"


_said = set()


def say_video_backend(stream=sys.stderr) -> str:
    """Print the decoder in use, once per process."""
    backend = video_backend()
    if backend not in _said:
        _said.add(backend)
        why = "" if backend == "torchcodec" else " (torchcodec does not load here: FFmpeg's shared libraries missing?)"
        print(f"video decoding: {backend}{why}", file=stream)
    return backend


def hub_offline() -> bool:
    from huggingface_hub import constants

    return bool(constants.HF_HUB_OFFLINE) or os.environ.get("HF_HUB_OFFLINE", "").lower() in ("1", "true", "yes")


def resolve_root(repo_id: str, root: str | Path | None = None) -> Path | None:
    """The local folder of `repo_id`: `root` when given; else lerobot's local folder `HF_LEROBOT_HOME/repo_id`
    when it holds a dataset; else the snapshot of an earlier hub download in lerobot's hub cache
    (`HF_LEROBOT_HOME/hub`, found with huggingface_hub's `try_to_load_from_cache`); else None."""
    if root is not None:
        return Path(root)
    from lerobot.utils.constants import HF_LEROBOT_HOME, HF_LEROBOT_HUB_CACHE

    local = Path(HF_LEROBOT_HOME) / repo_id
    if (local / "meta" / "info.json").is_file():
        return local
    from huggingface_hub import try_to_load_from_cache
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    for revision in (CODEBASE_VERSION, None):
        try:
            hit = try_to_load_from_cache(repo_id, "meta/info.json", cache_dir=HF_LEROBOT_HUB_CACHE,
                                         revision=revision, repo_type="dataset")
        except Exception:  # noqa: BLE001 - an id the hub client refuses is simply not cached
            hit = None
        if isinstance(hit, str):
            return Path(hit).parents[1]
    return None


def open_source_dataset(repo_id: str, root: str | Path | None = None, *, progress: bool = True):
    """A LeRobotDataset by repo id (module doc). Offline and not cached, or not a dataset: a ForkError naming the
    repo id and the folder looked in."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import HF_LEROBOT_HOME

    folder = resolve_root(repo_id, root)
    if folder is not None and not (folder / "meta" / "info.json").is_file():
        raise ForkError(f"not a LeRobot dataset root (no meta/info.json) for repo id {repo_id!r}", file=folder)
    if folder is None and hub_offline():
        raise ForkError(f"dataset {repo_id!r} is neither in lerobot's local folder nor in its hub cache, and the hub "
                        f"is offline (HF_HUB_OFFLINE); pass --root DIR or download it first",
                        file=Path(HF_LEROBOT_HOME) / repo_id)
    try:
        dataset = LeRobotDataset(repo_id, root=folder, video_backend=video_backend())
    except Exception as err:  # noqa: BLE001 - any load or download failure is bad input named by its folder
        raise ForkError(f"cannot load the LeRobot dataset {repo_id!r} ({type(err).__name__}: {err})",
                        file=folder or Path(HF_LEROBOT_HOME) / repo_id) from None
    if dataset.meta.video_keys and progress:
        say_video_backend()
    return dataset
