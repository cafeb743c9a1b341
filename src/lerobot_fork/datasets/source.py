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
    if folder is not None and hub_offline():  # online, lerobot fetches what is missing; offline, name it here
        check_dataset_files(folder, read=False)
    try:
        dataset = LeRobotDataset(repo_id, root=folder, video_backend=video_backend())
    except Exception as err:  # noqa: BLE001 - any load or download failure is bad input named by its file
        if folder is not None:
            check_dataset_files(folder, read=True)  # raises naming the damaged file, where one is
        raise ForkError(f"cannot load the LeRobot dataset {repo_id!r} ({type(err).__name__}: {err})",
                        file=folder or Path(HF_LEROBOT_HOME) / repo_id) from None
    if dataset.meta.video_keys and progress:
        say_video_backend()
    return dataset


def read_parquet_columns(path: Path, keep=None):
    """The columns of the parquet file at `path` whose names pass `keep` (None: all), as a table of one chunk per
    column, parsing the file's footer once and letting go of it after.

    `pq.read_table` goes through Arrow's dataset layer: it returns one chunk per row group (lerobot's
    meta/episodes has a row group per 10 episodes: 20,000 chunks at 200,000 episodes, about 260 MB of array
    objects for an 18 MB table) and is 3.5x slower; `read_schema` before it parses the footer (tens of MB of
    column statistics there) a second time."""
    import pyarrow.parquet as pq

    with pq.ParquetFile(path) as handle:
        names = handle.schema_arrow.names
        return handle.read(columns=None if keep is None else [n for n in names if keep(n)])


def check_dataset_files(root: Path, *, read: bool = True) -> None:
    """Raise a ForkError naming the first missing or unreadable file of the LeRobotDataset v3 at `root`:
    meta/info.json, meta/stats.json, meta/tasks.parquet, meta/episodes/*, and the data and video files the
    episodes point to. `read=False` only checks that they exist, that the metadata parses and that each data file
    ends in a parquet footer (cheap, before loading); `read=True` also reads every parquet file whole (after a
    load failed, to name the culprit)."""
    import json

    root = Path(root)

    def parquet(path: Path, whole: bool, columns=None):
        if not path.is_file():
            raise ForkError("file of the LeRobot dataset is missing (deleted or not downloaded?)", file=path)
        try:
            if columns is not None:  # only the columns named that the file has (not the per-episode stats)
                return read_parquet_columns(path, lambda name: name in columns)
            if whole:
                return read_parquet_columns(path)
            # cheap: the footer's length and magic at the end (parsing every data file's footer, tens of MB
            # each for thousands of episodes, is left to the reader of each episode, which names the file too)
            with path.open("rb") as f:
                size = f.seek(0, 2)
                f.seek(max(size - 8, 0))
                tail = f.read(8)
            if size < 12 or tail[4:] != b"PAR1" or int.from_bytes(tail[:4], "little") > size - 12:
                raise ValueError("no parquet footer at the end of the file (truncated?)")
            return None
        except Exception as err:  # noqa: BLE001 - pyarrow's errors for a damaged file vary
            raise ForkError(f"damaged parquet file of the LeRobot dataset ({type(err).__name__}: "
                            f"{' '.join(str(err).split())[:200]})", file=path) from None

    info_path = root / "meta" / "info.json"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ForkError(f"cannot read the dataset's info.json ({type(err).__name__}: {err})", file=info_path) \
            from None
    if not isinstance(info, dict):
        raise ForkError("the dataset's info.json is not a JSON object", file=info_path)
    stats_path = root / "meta" / "stats.json"
    if stats_path.exists():
        try:
            json.loads(stats_path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as err:
            raise ForkError(f"cannot read the dataset's stats.json ({type(err).__name__}: {err})",
                            file=stats_path) from None
    parquet(root / "meta" / "tasks.parquet", whole=True)
    episode_files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not episode_files:
        raise ForkError("no episode metadata (meta/episodes/chunk-*/file-*.parquet)", file=root / "meta" / "episodes")
    video_keys = [k for k, ft in (info.get("features") or {}).items() if ft.get("dtype") == "video"]
    wanted = ["data/chunk_index", "data/file_index",
              *[f"videos/{k}/{i}" for k in video_keys for i in ("chunk_index", "file_index")]]
    needed = set()
    for path in episode_files:
        table = parquet(path, whole=True, columns=wanted) if not read else parquet(path, whole=True)
        columns = table.column_names
        if "data/chunk_index" in columns and "data_path" in info:
            for chunk, file in zip(table["data/chunk_index"].to_pylist(), table["data/file_index"].to_pylist()):
                needed.add((root / info["data_path"].format(chunk_index=chunk, file_index=file), True))
        for key, ft in (info.get("features") or {}).items():
            if ft.get("dtype") == "video" and f"videos/{key}/chunk_index" in columns and "video_path" in info:
                for chunk, file in zip(table[f"videos/{key}/chunk_index"].to_pylist(),
                                       table[f"videos/{key}/file_index"].to_pylist()):
                    needed.add((root / info["video_path"].format(video_key=key, chunk_index=chunk,
                                                                  file_index=file), False))
    for path, is_parquet in sorted(needed):
        if is_parquet:
            parquet(path, whole=read)
        elif not path.is_file():
            raise ForkError("video file of the LeRobot dataset is missing (deleted or not downloaded?)", file=path)


class SourceDataset:
    """What `curate` reads of a LeRobotDataset without loading its frames: lerobot's metadata (`meta`,
    `features`, `root`) and an `EpisodeReader` (`episode_reader`) that reads one episode's rows at a time from the data files.
    `full()` opens the LeRobotDataset itself (for decoding videos or running an encoder), once, when asked;
    `hf_dataset` is its frames."""

    def __init__(self, repo_id: str, root: Path, meta):
        from lerobot_fork.datasets.episode_reader import EpisodeReader

        self.repo_id, self.root, self.meta = repo_id, Path(root), meta
        self.episode_reader = EpisodeReader(self.root, meta)
        self._full = None

    @property
    def features(self) -> dict:
        return self.meta.features

    def full(self, progress: bool = False):
        if self._full is None:
            self._full = open_source_dataset(self.repo_id, self.root, progress=progress)
        return self._full

    @property
    def hf_dataset(self):
        return self.full().hf_dataset


def _metadata_class():
    """lerobot's LeRobotDatasetMetadata, reading meta/episodes without the per-episode stats columns.

    lerobot's `load_episodes` loads every meta/episodes file whole through `Dataset.from_parquet` (an Arrow copy
    on disk, mapped: about 0.5 GB resident at 20,000 low-dim episodes) and then drops the `stats/*` columns
    from view. This reads only the other columns (pyarrow column projection), so `meta.episodes` holds the
    same columns and values in a few MB; info, tasks and stats.json come from lerobot's own loaders."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    class EpisodesWithoutStats(LeRobotDatasetMetadata):
        def _load_metadata(self):
            import hashlib

            import datasets
            import pyarrow as pa
            from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
            from lerobot.datasets.io_utils import load_info, load_stats, load_tasks
            from lerobot.datasets.utils import EPISODES_DIR, check_version_compatibility

            self.info = load_info(self.root)
            check_version_compatibility(self.repo_id, self._version, CODEBASE_VERSION)
            self.tasks = load_tasks(self.root) if self.total_tasks > 0 else None
            self.episodes = None
            if self.total_episodes > 0:
                paths = sorted((Path(self.root) / EPISODES_DIR).glob("*/*.parquet"))
                if not paths:
                    raise FileNotFoundError(Path(self.root) / EPISODES_DIR)
                tables, stamp = [], hashlib.sha256()
                for path in paths:
                    tables.append(read_parquet_columns(path, lambda name: not name.startswith("stats/")))
                    stat = path.stat()
                    stamp.update(f"{path}:{stat.st_size}:{stat.st_mtime_ns};".encode())
                # a fingerprint of the files: without one `datasets` dill-hashes the whole table (15 s at 20k episodes)
                self.episodes = datasets.Dataset(pa.concat_tables(tables, promote_options="default"),
                                                 fingerprint=stamp.hexdigest()[:16])
            self.stats = load_stats(self.root)

    return EpisodesWithoutStats


def open_source_metadata(repo_id: str, root: str | Path | None = None, *, progress: bool = True) -> SourceDataset:
    """A SourceDataset for `repo_id` (found as `open_source_dataset` finds it). A dataset that is not on this
    machine is downloaded whole first through `open_source_dataset` (online only)."""
    folder = resolve_root(repo_id, root)
    if folder is None or not (folder / "meta" / "info.json").is_file():
        dataset = open_source_dataset(repo_id, root, progress=progress)  # names the problem, or downloads
        return SourceDataset(repo_id, Path(dataset.root), dataset.meta)
    check_dataset_files(folder, read=False)
    try:
        meta = _metadata_class()(repo_id, root=folder)
    except Exception as err:  # noqa: BLE001 - any load failure is bad input named by its file
        check_dataset_files(folder, read=True)
        raise ForkError(f"cannot load the LeRobot dataset's metadata {repo_id!r} ({type(err).__name__}: {err})",
                        file=folder) from None
    if meta.video_keys and progress:
        say_video_backend()
    return SourceDataset(repo_id, folder, meta)
