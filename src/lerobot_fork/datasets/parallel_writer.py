"""Write a LeRobotDataset v3.0 in parts that can run anywhere (Ray tasks), then its metadata once.

`write_lerobot_dataset` writes episodes one after another, and lerobot's file-size rule decides which file each
goes to, so no episode can be written before the one ahead of it. Here part k holds a contiguous run of output
episodes whose global episode and frame indices the caller knows beforehand (from the kept lengths); each part
writes its own data file and its own meta/episodes file (both chunk k // chunks_size, file k % chunks_size),
each under a temporary name renamed when complete, so a part that runs again (a retried task) replaces them
whole. Its meta/episodes rows are the sequential writer's (same columns, order and types: lerobot's metadata
buffer turned into a table, `lerobot_writer.episode_meta_table`), in one row group per part instead of lerobot's
10 episodes, so the driver writes no row of it. `Finisher` then folds the per-episode stats in episode order as
the sequential writer does and writes info.json and stats.json with lerobot's functions: every frame,
meta/episodes row and stats.json equal the sequential writer's, only the split into files (the placement
columns data/* and meta/episodes/*) differs. Video files are not parts: the caller cuts them first (`video_cut`,
a job per source file) and hands each part its episodes' video metadata and stats, which the part puts where
the sequential writer does.

A part's result travels back as a few scalars per episode and its episodes' stats packed in one buffer
(`PackedStats`): Ray's serializer treats every numpy array on its own, and the 80 small arrays of a Can-sized
episode's stats cost about 3 ms an episode between the worker's put and the driver's get, a third of the
episode's whole write (measured with 1,000 episodes: 3.1 s against 0.3 s packed).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.feature_utils import get_hf_features_from_features
from lerobot.datasets.io_utils import write_info, write_stats
from lerobot.datasets.utils import DATA_DIR, DEFAULT_EPISODES_PATH, EPISODES_DIR

from lerobot_fork.datasets.fast_stats import StatsFold
from lerobot_fork.datasets.lerobot_writer import (
    EpisodeArrays,
    _checked_features,
    _ordered_stats,
    episode_meta_row,
    episode_meta_table,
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
    caller (`write_part(videos=)` takes their per-episode metadata); the parts write the other features."""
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


@dataclass(frozen=True)
class PartRows:
    """What a part wrote: per episode its index and its last frame's global index + 1, and its stats, packed."""

    rows: list  # [(episode_index, dataset_to_index)]
    stats: PackedStats

    def __len__(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class PackedStats:
    """Per-episode stats [{feature: {statistic: array}}] as one byte buffer, the episodes of each distinct layout
    (keys, dtypes, shapes) one block of fixed-size records; `unpack` gives equal arrays (dtype, shape, bytes),
    writable and contiguous. Stats holding anything but numeric numpy arrays, or an empty dict, stay as they are
    (`loose`)."""

    layouts: tuple  # ((feature, statistic, dtype str, shape), ...) per distinct layout
    which: tuple  # layout index per episode
    data: bytes
    loose: list | None = None

    @classmethod
    def pack(cls, stats: list[dict]) -> PackedStats:
        if not all(s and all(ft and all(isinstance(v, np.ndarray) and v.dtype.kind in "biuf" for v in ft.values())
                             for ft in s.values()) for s in stats):
            return cls((), (), b"", list(stats))  # (an empty dict would vanish from the layout)
        layouts, which = {}, []
        for s in stats:
            layout = tuple((key, name, v.dtype.str, v.shape) for key, ft in s.items() for name, v in ft.items())
            which.append(layouts.setdefault(layout, len(layouts)))
        blocks = [[] for _ in layouts]
        for s, index in zip(stats, which):
            blocks[index].extend(np.ascontiguousarray(v).tobytes() for ft in s.values() for v in ft.values())
        return cls(tuple(layouts), tuple(which), b"".join(b for block in blocks for b in block))

    def unpack(self) -> list[dict]:
        if self.loose is not None:
            return self.loose
        counts = np.bincount(np.asarray(self.which, dtype=np.int64), minlength=len(self.layouts))
        buffer, offset, columns = bytearray(self.data), 0, []  # bytearray: writable arrays, as the originals
        for index, layout in enumerate(self.layouts):
            record = np.dtype([(f"f{j}", dtype, shape) for j, (_, _, dtype, shape) in enumerate(layout)])
            n = int(counts[index])
            records = np.frombuffer(buffer, record, n, offset)  # [n] records of this layout
            offset += n * record.itemsize
            columns.append([np.ascontiguousarray(records[f"f{j}"]) for j in range(len(layout))])  # [n, *shape]
        seen, out = [0] * len(self.layouts), []
        for index in self.which:
            k, stats = seen[index], {}
            seen[index] += 1
            for (key, name, _, _), column in zip(self.layouts[index], columns[index]):
                if key not in stats:
                    stats[key] = {}
                stats[key][name] = column[k, ...]  # [k, ...]: a 0-d array stays an array
            out.append(stats)
        return out


_PART_TMP_MARK = ".partial-"  # a part's files are written as .<file>.partial-<pid>, then renamed


def write_part(staging: Path, layout: Layout, part: int, episodes: Iterable[EpisodeArrays], first_episode: int,
               first_index: int, videos: Sequence | None = None) -> PartRows:
    """Write `episodes` (output episodes first_episode, first_episode + 1, ..., frames from global index
    first_index on) as part `part`'s data file and meta/episodes file. videos: one `video_cut.EpisodeVideos` per
    episode (its video files' metadata and stats), for a dataset with video features."""
    hf_schema = get_hf_features_from_features(layout.all_features).arrow_schema
    chunk, file = divmod(int(part), layout.chunks_size)
    paths = [Path(staging) / layout.data_path.format(chunk_index=chunk, file_index=file),
             Path(staging) / DEFAULT_EPISODES_PATH.format(chunk_index=chunk, file_index=file)]
    tmps = [path.with_name(f".{path.name}{_PART_TMP_MARK}{os.getpid()}") for path in paths]
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
    rows, stats_of, index, writer = [], [], int(first_index), None
    try:
        for k, episode in enumerate(episodes):
            task = episode.get("task")
            if task not in layout.tasks:
                raise ForkError(f"task {task!r} was not declared to prepare()", episode=first_episode + k, key="task")
            table, stats, length = episode_table(episode, layout.features, layout.all_features, hf_schema,
                                                 first_episode + k, index, layout.fps, layout.tasks.index(task))
            if writer is None:
                writer = pq.ParquetWriter(tmps[0], schema=table.schema, compression="snappy", use_dictionary=True)
            writer.write_table(table)
            fields = {"episode_index": first_episode + k, "tasks": [task], "length": length,
                      "data/chunk_index": chunk, "data/file_index": file, "dataset_from_index": index,
                      "dataset_to_index": index + length}
            if videos is not None and k >= len(videos):
                raise ForkError(f"videos made for {len(videos)} episodes of this part only", episode=first_episode + k)
            row, stats = episode_meta_row(fields, stats, None if videos is None else videos[k], layout.all_features)
            rows.append(row | {"meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file})
            stats_of.append(stats)
            index += length
        if writer is not None:
            writer.close()
            writer = None
            pq.write_table(episode_meta_table(rows), tmps[1], compression="snappy", use_dictionary=True)
            for tmp, path in zip(tmps, paths):
                os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.close()
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
    return PartRows([(row["episode_index"], row["dataset_to_index"]) for row in rows], PackedStats.pack(stats_of))


def remove_killed_parts_files(staging: Path) -> None:
    """Remove the temporary files that write_part's killed workers left under `staging` (a killed process runs
    no `finally`; its retry wrote the part under its own pid). Call it once every part has finished."""
    name = re.compile(r"\..+" + re.escape(_PART_TMP_MARK) + r"\d+")  # .<file>.partial-<pid>
    for folder in (DATA_DIR, EPISODES_DIR):
        for path in list((Path(staging) / folder).rglob(f".*{_PART_TMP_MARK}*")):
            if name.fullmatch(path.name):
                path.unlink(missing_ok=True)


class Finisher:
    """info.json and stats.json of the episodes the parts wrote, taken part by part in episode order (`add`, as
    the parts' results arrive, so the driver folds stats while the workers still write), written by `close`."""

    def __init__(self, staging: Path, meta):
        self.staging, self.meta = Path(staging), meta
        self._stats, self._example, self._next, self._frames = StatsFold(), None, 0, 0

    def add(self, part: PartRows) -> None:
        for (episode, to_index), stats in zip(part.rows, part.stats.unpack(), strict=True):
            if episode != self._next:
                raise ForkError(f"the parts do not hold episodes 0..N-1 in order: episode {episode} where "
                                f"{self._next} was due", file=self.staging)
            self._example = stats
            self._stats.add(stats)  # same fold as LeRobotDatasetMetadata.save_episode
            self._next += 1
            self._frames = int(to_index)

    def close(self) -> None:
        if not self._next:
            raise ForkError("the parts wrote no episode", file=self.staging)
        remove_killed_parts_files(self.staging)
        info = self.meta.info
        info.total_episodes, info.total_frames = self._next, self._frames
        info.total_tasks = len(self.meta.tasks)
        info.splits = {"train": f"0:{info.total_episodes}"}
        write_info(info, self.staging)
        write_stats(_ordered_stats(self._stats.result(), self.meta.features, self._example), self.staging)
