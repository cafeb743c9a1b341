"""Write a LeRobotDataset v3.0 in parts that can run anywhere (Ray tasks), then its metadata once.

`write_lerobot_dataset` writes episodes one after another, and lerobot's file-size rule decides which data file
each goes to, so no episode can be written before the one ahead of it. Here part k holds a contiguous run of
output episodes whose global episode and frame indices the caller knows beforehand (from the kept lengths);
each part writes its own data file (chunk k // chunks_size, file k % chunks_size) under a temporary name and
renames it when complete, so a part that runs again (a retried task) replaces its file whole. `Finisher` then
writes meta/episodes, info.json and stats.json with lerobot's functions, folding the per-episode stats in
episode order as the sequential writer does: every frame and stats.json equal the sequential writer's, only
the split into data files differs. Video files are not parts: the caller cuts them (`video_cut`, a job per
source file) and hands their per-episode metadata and stats to the Finisher, which puts them where the
sequential writer does.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.feature_utils import get_hf_features_from_features
from lerobot.datasets.io_utils import write_info, write_stats
from lerobot.utils.utils import flatten_dict

from lerobot_fork.datasets.fast_stats import StatsFold
from lerobot_fork.datasets.lerobot_writer import (
    EpisodeArrays,
    _checked_features,
    _EpisodeMetaFiles,
    _ordered_stats,
    episode_table,
)
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class Layout:
    """What a part needs to know of the dataset being written (small, picklable)."""

    features: dict  # user features, checked
    all_features: dict  # with lerobot's default features, in its order
    fps: int
    data_path: str
    chunks_size: int
    tasks: tuple  # task index = position


def prepare(staging: Path, repo_id: str, fps: int, features: dict, tasks, *, robot_type=None):
    """Create the dataset's metadata at `staging` (lerobot's `LeRobotDatasetMetadata.create`, tasks in the order
    given) and return (meta, Layout) for the parts. Video features are declared here, their files made by the
    caller (`Finisher(videos=)` takes their per-episode metadata); the parts write the other features."""
    features = _checked_features(features)
    video_keys = [k for k, ft in features.items() if ft["dtype"] == "video"]
    meta = LeRobotDatasetMetadata.create(repo_id, fps=fps, features=features, robot_type=robot_type, root=staging,
                                         use_videos=bool(video_keys))
    tasks = list(dict.fromkeys(tasks))
    if not tasks:
        raise ForkError("no episodes to write", file=staging)
    meta.save_episode_tasks(tasks)
    array_features = {k: ft for k, ft in features.items() if k not in video_keys}
    layout = Layout(array_features, dict(meta.features), int(fps), meta.data_path, int(meta.chunks_size),
                    tuple(tasks))
    return meta, layout


def write_part(staging: Path, layout: Layout, part: int, episodes: Iterable[EpisodeArrays], first_episode: int,
               first_index: int) -> list[dict]:
    """Write `episodes` (output episodes first_episode, first_episode + 1, ..., frames from global index
    first_index on) as part `part`'s data file. Returns one row per episode: its meta/episodes fields and
    "stats" (lerobot's per-episode stats)."""
    hf_schema = get_hf_features_from_features(layout.all_features).arrow_schema
    chunk, file = divmod(int(part), layout.chunks_size)
    path = Path(staging) / layout.data_path.format(chunk_index=chunk, file_index=file)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    rows, index, writer = [], int(first_index), None
    try:
        for k, episode in enumerate(episodes):
            task = episode.get("task")
            if task not in layout.tasks:
                raise ForkError(f"task {task!r} was not declared to prepare()", episode=first_episode + k, key="task")
            table, stats, length = episode_table(episode, layout.features, layout.all_features, hf_schema,
                                                 first_episode + k, index, layout.fps, layout.tasks.index(task))
            if writer is None:
                writer = pq.ParquetWriter(tmp, schema=table.schema, compression="snappy", use_dictionary=True)
            writer.write_table(table)
            rows.append({"episode_index": first_episode + k, "tasks": [task], "length": length,
                         "data/chunk_index": chunk, "data/file_index": file, "dataset_from_index": index,
                         "dataset_to_index": index + length, "stats": stats})
            index += length
        if writer is not None:
            writer.close()
            writer = None
            os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.close()
        tmp.unlink(missing_ok=True)
    return rows


class Finisher:
    """meta/episodes, info.json and stats.json of the episodes the parts wrote, taken part by part in episode
    order (`add`, as the parts' results arrive, so the driver folds stats while the workers still write), then
    written by `close`."""

    def __init__(self, staging: Path, meta, videos=None):
        self.staging, self.meta, self.videos = Path(staging), meta, videos  # videos: one EpisodeVideos per episode
        self._episodes = _EpisodeMetaFiles(self.staging, meta)
        self._stats, self._example, self._next, self._frames = StatsFold(), None, 0, 0

    def add(self, rows: list[dict]) -> None:
        for row in rows:
            if row["episode_index"] != self._next:
                raise ForkError(f"the parts do not hold episodes 0..N-1 in order: episode {row['episode_index']} "
                                f"where {self._next} was due", file=self.staging)
            stats, fields = row["stats"], {k: v for k, v in row.items() if k != "stats"}
            if self.videos is not None:  # as the sequential writer: video fields after the data placement
                if self._next >= len(self.videos):
                    raise ForkError(f"videos made for {len(self.videos)} episodes only", episode=self._next)
                fields |= dict(self.videos[self._next].meta)
                merged = {**stats, **self.videos[self._next].stats}
                stats = {k: merged[k] for k in self.meta.features if k in merged}  # feature order, as lerobot's
            self._example = stats
            self._episodes.append(fields | flatten_dict({"stats": stats}))
            self._stats.add(stats)
            self._next += 1
            self._frames = int(row["dataset_to_index"])

    def close(self) -> None:
        self._episodes.close()
        if not self._next:
            raise ForkError("the parts wrote no episode", file=self.staging)
        info = self.meta.info
        info.total_episodes, info.total_frames = self._episodes.total_episodes, self._frames
        info.total_tasks = len(self.meta.tasks)
        info.splits = {"train": f"0:{info.total_episodes}"}
        write_info(info, self.staging)
        write_stats(_ordered_stats(self._stats.result(), self.meta.features, self._example), self.staging)
