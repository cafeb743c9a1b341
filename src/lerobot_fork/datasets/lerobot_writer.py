"""Write a LeRobotDataset v3.0 from whole-episode arrays, without a Python call per frame.

`write_lerobot_dataset` produces what lerobot's own `LeRobotDataset.create` / `add_frame` / `save_episode` /
`finalize` loop produces for the same frames (`write_with_add_frame`, kept here as the reference and for
video features): the same data parquet (one row group per episode, same schema, same file split rule),
the same meta/episodes parquet (row groups of `metadata_buffer_size` episodes, 10 as in lerobot), and
meta/info.json, meta/tasks.parquet, meta/stats.json through lerobot's `LeRobotDatasetMetadata.create`,
`save_episode_tasks`, `write_info`, `write_stats`.
Per-episode stats are lerobot's `compute_episode_stats` (numeric features through `fast_stats`, its
bit-identical vectorised form) and are folded as its `aggregate_stats` folds them, in the same order as
lerobot (`fast_stats.StatsFold`, the same arithmetic on all features at once), so stats.json matches to the bit.
What it skips is the per-frame work (`add_frame` validation, one PNG file per frame, `Dataset.from_dict`
and `embed_images` per episode) and rewriting info.json and stats.json after every episode.

Outputs are built in a hidden staging folder next to `root` and moved into place when complete.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
import PIL.Image
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets.compute_stats import (
    auto_downsample_height_width,
    get_feature_stats,
    sample_indices,
)
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.feature_utils import get_hf_features_from_features
from lerobot.datasets.io_utils import get_file_size_in_mb, write_info, write_stats
from lerobot.datasets.utils import DEFAULT_EPISODES_PATH, DEFAULT_IMAGE_PATH, update_chunk_file_indices
from lerobot.utils.constants import DEFAULT_FEATURES
from lerobot.utils.utils import flatten_dict
from tqdm import tqdm

from lerobot_fork.datasets.fast_stats import StatsFold, numeric_episode_stats
from lerobot_fork.errors import ForkError, io_error

EpisodeArrays = Mapping[str, "np.ndarray | str"]  # {feature key: [T, ...]} plus "task": str

PNG_COMPRESS_LEVEL = 6  # what lerobot's add_frame uses for "image" features
_NO_NUMERIC_STATS = ("string", "language", "image", "video")
_SUPPORTED_DTYPES = ("float32", "float64", "int64", "int32", "int16", "int8", "uint8", "bool")


def write_lerobot_dataset(
    root: Path,
    repo_id: str,
    fps: int,
    features: dict,
    episodes: Iterable[EpisodeArrays],
    *,
    robot_type: str | None = None,
    overwrite: bool = False,
    use_videos: bool = False,
    before_publish: Callable[[Path], None] | None = None,
    videos: Callable[[Path], Sequence] | None = None,
    progress: bool = True,
    metadata_buffer_size: int = 10,
) -> Path:
    """Write `episodes` as a LeRobotDataset v3.0 at `root` and return `root`.

    `features` are the user features in lerobot's form ({key: {"dtype", "shape", "names"}}, without the
    default timestamp/frame_index/... features); "image" features take uint8 arrays [T, H, W, C].
    Each episode maps every feature key to an array [T, *shape] (shape (1,) features also take [T]) and
    "task" to a string. `before_publish(staging_root)` runs once the dataset is complete and before it
    is moved into place (e.g. to add a sidecar under meta/). On any error, nothing is left at `root`.
    Video features: with `videos`, their files are already made: `videos(staging_root)` writes them under the
    staging root and returns one entry per episode, in order, with `.meta` (the episode's `videos/<key>/...`
    columns) and `.stats` ({key: per-episode stats}); the episodes then hold no arrays for those keys
    (`datasets.video_cut.write_kept_videos` is such a function). Without it, `use_videos=True` or a video
    feature falls back to lerobot's own per-frame loop, which encodes the frames it is given.
    metadata_buffer_size: lerobot's knob of the same name (`LeRobotDataset.create`): episodes per meta/episodes
    row group. An open Parquet writer holds about 1 KB per column chunk until its file closes (88 KB per
    row group of lerobot's 89 low-dim columns: 280 MB for a 100 MB file of 32,000 episodes in groups of 10).
    """
    root = Path(root)
    features = _checked_features(features)
    with staged_directory(root, overwrite=overwrite) as staging:
        has_video = any(ft["dtype"] == "video" for ft in features.values())
        if videos is None and (use_videos or has_video):
            write_with_add_frame(
                staging, repo_id, fps, features, episodes, robot_type=robot_type, use_videos=True,
                metadata_buffer_size=metadata_buffer_size,
            )
        else:
            _write_episodes(staging, repo_id, fps, features, episodes, robot_type=robot_type,
                            videos=videos if has_video else None, progress=progress,
                            metadata_buffer_size=metadata_buffer_size)
        if before_publish is not None:
            before_publish(staging)
    return root


def write_with_add_frame(
    root: Path,
    repo_id: str,
    fps: int,
    features: dict,
    episodes: Iterable[EpisodeArrays],
    *,
    robot_type: str | None = None,
    use_videos: bool = False,
    metadata_buffer_size: int = 10,
) -> Path:
    """lerobot's plain loop: `LeRobotDataset.create`, `add_frame` per frame, `save_episode`, `finalize`.

    The reference `write_lerobot_dataset` is checked against, and the benchmark's baseline.
    `root` must not exist.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset.create(
        repo_id, fps=fps, features=features, root=root, robot_type=robot_type, use_videos=use_videos,
        metadata_buffer_size=metadata_buffer_size,
    )
    try:
        for episode in tqdm(episodes, desc="add_frame", unit="episode", total=_length(episodes)):
            length = _episode_length(episode, features)
            for t in range(length):
                frame = {key: _frame_value(np.asarray(episode[key])[t], features[key]) for key in features}
                dataset.add_frame({**frame, "task": episode["task"]})
            dataset.save_episode()
    finally:
        dataset.finalize()
    return Path(root)


STAGING_OWNER = ".lerobot_fork_owner"  # in each staging folder: "<pid> <host>" of the run writing it


@contextlib.contextmanager
def staged_directory(root: Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a not-yet-existing path in a hidden folder `.<name>.partial-XXXXXXXX` next to `root`; on success
    move it to `root`.

    An existing `root` is refused unless `overwrite`, and then only if it is empty or a LeRobot dataset
    (has meta/info.json). On any exception (KeyboardInterrupt included) the staging folder is removed
    and `root` is left as it was. A run killed outright (kill -9, power loss) cannot clean up: the next run
    for the same `root` removes such leftovers (`remove_stale_staging`) and says so on stderr.
    I/O failures (disk full, read-only file system, no permission, a file in the way) are ForkErrors naming
    the path (errors.io_error).
    """
    root = Path(root).absolute()
    started = time.time()
    if root.exists() or root.is_symlink():
        if not overwrite:
            raise ForkError("output exists; pass overwrite to replace it", file=root)
        if not (root.is_dir() and (not any(root.iterdir()) or (root / "meta" / "info.json").is_file())):
            raise ForkError("refusing to overwrite: not an empty folder or a LeRobot dataset", file=root)
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        for line in remove_stale_staging(root, before=started):
            print(line, file=sys.stderr)
        holder = Path(tempfile.mkdtemp(prefix=f".{root.name}.partial-", dir=root.parent))
    except OSError as err:  # the folder the output goes in (not tempfile's candidate name)
        raise io_error(err, root.parent, name_path=True) from err
    try:
        (holder / STAGING_OWNER).write_text(f"{os.getpid()} {socket.gethostname()}\n")
        staging = holder / root.name
        yield staging
        if not staging.is_dir():
            raise ForkError("nothing was written", file=root)
        if root.exists():
            os.replace(root, holder / "replaced")
        os.replace(staging, root)
    except OSError as err:
        raise io_error(err, root) from err
    finally:
        shutil.rmtree(holder, ignore_errors=True)


def remove_stale_staging(root: Path, *, before: float) -> list[str]:
    """Remove the staging folders of earlier runs for `root` that were killed: folders next to `root` named
    exactly `.<name>.partial-XXXXXXXX` (tempfile's 8 characters), last changed before `before` (a time stamp),
    whose owner file names a process of this host that no longer runs (or that have no owner file). Nothing
    else is touched. Returns one line per folder removed or left (owner still running, cannot remove)."""
    root = Path(root).absolute()
    pattern = re.compile(re.escape(f".{root.name}.partial-") + r"[a-z0-9_]{8}")
    lines = []
    try:
        candidates = sorted(p for p in root.parent.iterdir() if pattern.fullmatch(p.name))
    except OSError:
        return lines
    for folder in candidates:
        try:
            if folder.is_symlink() or not folder.is_dir() or folder.stat().st_mtime >= before:
                continue
            owner = _staging_owner(folder)
        except OSError:
            continue
        if owner is not None:
            lines.append(f"left staging folder {folder} in place: its run (pid {owner}) may still be running; "
                         "remove it by hand if not")
            continue
        shutil.rmtree(folder, ignore_errors=True)
        lines.append(f"removed staging folder {folder} of an earlier run that was killed" if not folder.exists()
                     else f"could not remove the stale staging folder {folder}: remove it by hand")
    return lines


def _staging_owner(folder: Path) -> int | None:
    """The pid of the live process of this host that owns `folder`, else None."""
    try:
        pid_text, host = (folder / STAGING_OWNER).read_text().split()
        pid = int(pid_text)
    except (OSError, ValueError):
        return None
    if host != socket.gethostname():
        return pid  # another machine's run (a shared file system): cannot tell, leave it
    if pid == os.getpid():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return pid  # alive, someone else's
    return pid


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of one uint8 image [H, W, C], encoded as lerobot's `write_image` does for image features."""
    buffer = io.BytesIO()
    PIL.Image.fromarray(image).save(buffer, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buffer.getvalue()


def image_episode_stats(images: np.ndarray, feature: dict) -> dict[str, np.ndarray]:
    """lerobot's per-episode stats of an image feature, from the arrays [T, H, W, C] instead of PNG files.

    Same sampling (`sample_indices`, `auto_downsample_height_width`) and the same `get_feature_stats`
    call as `compute_episode_stats`; PNG is lossless, so the numbers are those of the add_frame loop.
    """
    sampled = np.stack(
        [auto_downsample_height_width(images[i].transpose(2, 0, 1)) for i in sample_indices(len(images))]
    )  # [S, C, h, w]
    stats = get_feature_stats(sampled, axis=(0, 2, 3), keepdims=True)
    scale = 1.0 if (feature.get("info") or {}).get("is_depth_map", False) else 255.0
    return {k: v if k == "count" else np.squeeze(v / scale, axis=0) for k, v in stats.items()}


# ---------------------------------------------------------------------------------------------------------


def _write_episodes(
    root: Path, repo_id: str, fps: int, features: dict, episodes: Iterable[EpisodeArrays], *, robot_type,
    videos: Callable[[Path], Sequence] | None = None, progress: bool = True, metadata_buffer_size: int,
) -> None:
    meta = LeRobotDatasetMetadata.create(
        repo_id, fps=fps, features=features, robot_type=robot_type, root=root, use_videos=videos is not None
    )
    if videos is not None:
        videos = list(videos(root))  # the video files first: their metadata goes into every episode row
    video_keys = {k for k, ft in features.items() if ft["dtype"] == "video"}
    array_features = {k: ft for k, ft in features.items() if k not in video_keys}
    all_features = meta.features  # user features + DEFAULT_FEATURES, lerobot's order
    hf_schema = get_hf_features_from_features(all_features).arrow_schema
    data, episode_meta = _DataFiles(root, meta), _EpisodeMetaFiles(root, meta, metadata_buffer_size)
    dataset_stats = StatsFold()  # lerobot's aggregate_stats fold, bit-identical (fast_stats)
    try:
        for episode_index, episode in enumerate(
            tqdm(episodes, desc="write", unit="episode", total=_length(episodes), disable=not progress)
        ):
            task = episode.get("task")
            if not isinstance(task, str) or not task:
                raise ForkError("episode needs a non-empty 'task' string", episode=episode_index, key="task")
            if meta.tasks is None or task not in meta.tasks.index:
                meta.save_episode_tasks([task])  # lerobot writes meta/tasks.parquet
            table, stats, length = episode_table(episode, array_features, all_features, hf_schema, episode_index,
                                                 data.total_frames, fps, meta.get_task_index(task))
            if videos is not None and episode_index >= len(videos):
                raise ForkError(f"videos made for {len(videos)} episodes only", episode=episode_index)
            placement = data.append(table)
            row, stats = episode_meta_row({"episode_index": episode_index, "tasks": [task], "length": length,
                                           **placement}, stats, None if videos is None else videos[episode_index],
                                          all_features)
            episode_meta.append(row)
            # same fold as LeRobotDatasetMetadata.save_episode, so the floats match the add_frame loop
            dataset_stats.add(stats)
        if dataset_stats.result() is None:
            raise ForkError("no episodes to write", file=root)
    finally:
        data.close()
        episode_meta.close()
    meta.info.total_episodes = episode_meta.total_episodes
    meta.info.total_frames = data.total_frames
    meta.info.total_tasks = len(meta.tasks)
    meta.info.splits = {"train": f"0:{meta.info.total_episodes}"}
    write_info(meta.info, root)
    write_stats(_ordered_stats(dataset_stats.result(), all_features, stats), root)


def episode_table(episode: EpisodeArrays, array_features: dict, all_features: dict, hf_schema: pa.Schema,
                  episode_index: int, first_index: int, fps: int, task_index: int) -> tuple[pa.Table, dict, int]:
    """One episode's data rows as lerobot's save_episode writes them, its per-episode stats, and its length."""
    length = _episode_length(episode, array_features, episode_index)
    columns = _episode_columns(episode, array_features, length, episode_index, first_index, fps)
    columns["task_index"] = np.full(length, task_index, dtype=np.int64)  # [T]
    stats = _episode_stats(columns, all_features)
    table = pa.Table.from_arrays(
        [_arrow_column(columns[key], hf_schema.field(key).type, all_features[key]) for key in hf_schema.names],
        schema=hf_schema,
    )
    return table, stats, length


def _ordered_stats(stats: dict, features: dict, example: dict) -> dict:
    """`stats` with a fixed key order: lerobot's aggregate_stats keys its result by a set of strings, whose order
    follows the hash seed (PYTHONHASHSEED), so stats.json changed byte order from run to run. Features go in
    info.json's order, each feature's statistics in the order compute_episode_stats gives them (`example`, one
    episode's stats); anything else after, sorted."""
    def ordered(keys, preferred):
        return [k for k in preferred if k in keys] + sorted(k for k in keys if k not in preferred)

    return {key: {name: stats[key][name] for name in ordered(stats[key], list(example.get(key, ())))}
            for key in ordered(stats, list(features))}


def episode_meta_row(fields: dict, stats: dict, video, features: dict) -> tuple[dict, dict]:
    """An episode's meta/episodes row without its meta/episodes placement (`fields`, then its video files'
    fields, then its flattened stats) and its stats, `video` (a video_cut.EpisodeVideos, or None) merged in
    in lerobot's feature order."""
    if video is not None:
        fields = fields | dict(video.meta)
        merged = {**stats, **video.stats}
        stats = {k: merged[k] for k in features if k in merged}
    return fields | flatten_dict({"stats": stats}), stats


def episode_meta_table(rows: list[dict]) -> pa.Table:
    """meta/episodes rows as lerobot's metadata buffer becomes a table: arrays as lists, types inferred."""
    return pa.Table.from_pydict({key: [row[key].tolist() if isinstance(row[key], np.ndarray) else row[key]
                                       for row in rows] for key in rows[0]})


class _EpisodeMetaFiles:
    """meta/episodes/*.parquet as LeRobotDatasetMetadata writes them: rows buffered and flushed as row
    groups of `buffer_size` (lerobot's metadata_buffer_size), a new file when lerobot's size test
    says so."""

    def __init__(self, root: Path, meta: LeRobotDatasetMetadata, buffer_size: int):
        self._root, self._meta, self._buffer_size = root, meta, buffer_size
        self._buffer: list[dict] = []
        self._writer: pq.ParquetWriter | None = None
        self._latest: dict | None = None
        self._chunk, self._file = 0, 0
        self.total_episodes = 0

    def append(self, row: dict) -> None:
        if self._latest is not None:
            path = self._writer.where if self._writer is not None else self._path()
            if Path(path).exists():  # lerobot's test, including its use of the episode index as a count
                size_mb = get_file_size_in_mb(Path(path))
                per_row = (
                    size_mb / self._latest["episode_index"] if self._latest["episode_index"] > 0 else 0.0
                )
                if size_mb + per_row * row["length"] >= self._meta.data_files_size_in_mb:
                    self._flush()
                    self._chunk, self._file = update_chunk_file_indices(
                        self._chunk, self._file, self._meta.chunks_size
                    )
                    self._close_writer()
        row = {**row, "meta/episodes/chunk_index": self._chunk, "meta/episodes/file_index": self._file}
        self._buffer.append(row)
        self._latest = row
        self.total_episodes += 1
        if len(self._buffer) >= self._buffer_size:
            self._flush()

    def close(self) -> None:
        self._flush()
        self._close_writer()

    def _path(self) -> Path:
        return self._root / DEFAULT_EPISODES_PATH.format(chunk_index=self._chunk, file_index=self._file)

    def _flush(self) -> None:
        if not self._buffer:
            return
        table = episode_meta_table(self._buffer)
        if self._writer is None:
            path = self._path()
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(
                path, schema=table.schema, compression="snappy", use_dictionary=True
            )
        else:
            table = table.select(self._writer.schema.names)
        self._writer.write_table(table)
        self._buffer.clear()

    def _close_writer(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class _DataFiles:
    """The data parquet files: one row group per episode, a new file when lerobot's size rule says so."""

    def __init__(self, root: Path, meta: LeRobotDatasetMetadata):
        self._root, self._meta = root, meta
        self._writer: pq.ParquetWriter | None = None
        self._path: Path | None = None
        self._chunk, self._file = 0, 0
        self._file_start = 0  # global index of the first frame in the open file
        self._next_index = 0  # global index of the next frame

    def append(self, table: pa.Table) -> dict:
        frames = table.num_rows
        if self._writer is not None:  # same test as lerobot's DatasetWriter._save_episode_data
            size_mb = get_file_size_in_mb(self._path)
            in_file = self._next_index - self._file_start
            per_frame = size_mb / in_file if in_file > 0 else 0
            if size_mb + per_frame * frames >= self._meta.data_files_size_in_mb:
                self._chunk, self._file = update_chunk_file_indices(
                    self._chunk, self._file, self._meta.chunks_size
                )
                self.close()
                self._file_start = self._next_index
        if self._writer is None:
            self._path = self._root / self._meta.data_path.format(
                chunk_index=self._chunk, file_index=self._file
            )
            self._path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(
                self._path, schema=table.schema, compression="snappy", use_dictionary=True
            )
        self._writer.write_table(table)
        placement = {
            "data/chunk_index": self._chunk,
            "data/file_index": self._file,
            "dataset_from_index": self._next_index,
            "dataset_to_index": self._next_index + frames,
        }
        self._next_index += frames
        return placement

    @property
    def total_frames(self) -> int:
        return self._next_index

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _episode_columns(
    episode: EpisodeArrays, features: dict, length: int, episode_index: int, first_index: int, fps: int
) -> dict[str, np.ndarray]:
    """Every column of one episode as lerobot's save_episode holds it before stats (task_index added later)."""
    columns = {}
    for key, ft in features.items():
        value = np.asarray(episode[key])
        expected = tuple(ft["shape"])
        if ft["dtype"] == "image":
            if value.dtype != np.uint8 or value.shape[1:] != expected:
                raise ForkError(
                    f"image must be uint8 [T, {', '.join(map(str, expected))}], found {value.dtype} {value.shape}",
                    episode=episode_index,
                    key=key,
                )
            columns[key] = value  # [T, H, W, C]
            continue
        if expected == (1,) and value.ndim == 1:
            value = value[:, None]
        if value.shape[1:] != expected:
            raise ForkError(
                f"expected shape [T, {expected}], found {value.shape}", episode=episode_index, key=key
            )
        target = np.dtype(ft["dtype"])
        if not np.can_cast(value.dtype, target, casting="same_kind"):
            raise ForkError(f"cannot store {value.dtype} as {target}", episode=episode_index, key=key)
        value = value.astype(target, copy=False)
        columns[key] = value.reshape(length) if expected == (1,) else value  # [T] or [T, D]
    frame_index = np.arange(length, dtype=np.int64)  # [T]
    columns["timestamp"] = frame_index / fps  # [T] float64, as add_frame's Python floats; stored as float32
    columns["frame_index"] = frame_index
    columns["episode_index"] = np.full(length, episode_index, dtype=np.int64)
    columns["index"] = np.arange(first_index, first_index + length, dtype=np.int64)
    return columns


def _episode_stats(columns: dict[str, np.ndarray], all_features: dict) -> dict[str, dict]:
    """Per-episode stats keyed in feature order, as lerobot's compute_episode_stats gives them."""
    numeric = numeric_episode_stats(
        {key: columns[key] for key, ft in all_features.items() if ft["dtype"] not in _NO_NUMERIC_STATS}
    )
    stats = {}
    for key, ft in all_features.items():
        if ft["dtype"] == "image":
            stats[key] = image_episode_stats(columns[key], ft)
        elif key in numeric:
            stats[key] = numeric[key]
    return stats


def _arrow_column(values: np.ndarray, arrow_type: pa.DataType, feature: dict) -> pa.Array:
    if feature["dtype"] == "image":
        png = pa.array([encode_png(image) for image in values], type=pa.binary())
        names = pa.array(
            [
                os.path.basename(DEFAULT_IMAGE_PATH.format(image_key="k", episode_index=0, frame_index=t))
                for t in range(len(values))
            ],
            type=pa.string(),
        )
        return pa.StructArray.from_arrays([png, names], fields=list(arrow_type))
    if pa.types.is_fixed_size_list(arrow_type):
        flat = np.ascontiguousarray(values, dtype=arrow_type.value_type.to_pandas_dtype()).reshape(-1)
        flat = pa.array(flat, type=arrow_type.value_type)
        return pa.FixedSizeListArray.from_arrays(flat, type=arrow_type)
    return pa.array(values.astype(arrow_type.to_pandas_dtype(), copy=False), type=arrow_type)


def _checked_features(features: dict) -> dict:
    if not features:
        raise ForkError("no features to write")
    clash = set(features) & (set(DEFAULT_FEATURES) | {"task"})
    if clash:
        raise ForkError(f"{sorted(clash)} are written by lerobot itself", key=min(clash))
    checked = {}
    for key, ft in features.items():
        shape = tuple(ft.get("shape", ()))
        dtype = ft.get("dtype")
        if "/" in key:
            raise ForkError("feature names must not contain '/'", key=key)
        if dtype == "image":
            if len(shape) != 3 or shape[2] not in (1, 3):
                raise ForkError(f"image features need shape (H, W, C), found {shape}", key=key)
        elif dtype == "video":
            pass
        elif dtype not in _SUPPORTED_DTYPES or len(shape) != 1:
            raise ForkError(
                f"supported: dtype in {_SUPPORTED_DTYPES} with shape (D,), or image; found {dtype} {shape}",
                key=key,
            )
        checked[key] = {**ft, "shape": shape}
    return checked


def _episode_length(episode: EpisodeArrays, features: dict, episode_index: int | None = None) -> int:
    missing = [key for key in features if key not in episode]
    extra = [key for key in episode if key not in features and key != "task"]
    if missing or extra:
        raise ForkError(
            f"episode keys differ from the features: missing {missing}, extra {extra}", episode=episode_index
        )
    lengths = {key: len(np.asarray(episode[key])) for key in features}
    length = next(iter(lengths.values()))
    if length == 0:
        raise ForkError("empty episode", episode=episode_index)
    for key, n in lengths.items():
        if n != length:
            raise ForkError(
                f"{n} frames where the other features have {length}", episode=episode_index, key=key
            )
    return length


def _frame_value(value: np.ndarray, feature: dict) -> np.ndarray:
    if feature["dtype"] in ("image", "video"):
        return value
    return np.asarray(value, dtype=feature["dtype"]).reshape(feature["shape"])


def _length(episodes: Iterable) -> int | None:
    try:
        return len(episodes)  # type: ignore[arg-type]
    except TypeError:
        return None
