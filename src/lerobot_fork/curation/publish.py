"""Push a curated dataset to the hub with lerobot's own `LeRobotDataset.push_to_hub` (no upload code of ours)."""

from __future__ import annotations

from pathlib import Path

from lerobot_fork.errors import ForkError


def push_curated(repo_id: str, root: Path, *, private: bool = False, tags: list[str] | None = None) -> None:
    """Push the LeRobotDataset at `root` as `repo_id` (lerobot creates the repo, uploads the folder and the
    dataset card). Offline or refused: a ForkError naming the repo id; the local dataset stays as written."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_fork.datasets.source import hub_offline, video_backend

    if hub_offline():
        raise ForkError(f"cannot push {repo_id!r}: the hub is offline (HF_HUB_OFFLINE); the curated dataset is "
                        "complete locally", file=root)
    dataset = LeRobotDataset(repo_id, root=root, video_backend=video_backend())
    try:
        dataset.push_to_hub(tags=["lerobot-fork", *(tags or [])], private=private)
    except Exception as err:  # noqa: BLE001 - auth, network, permissions: all reported with the repo id
        raise ForkError(f"push of {repo_id!r} failed ({type(err).__name__}: {err}); the curated dataset is complete "
                        "locally", file=root) from None
