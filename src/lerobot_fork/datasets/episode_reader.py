"""Read one episode's rows of a LeRobotDataset v3.0 straight from its data parquet files, in bounded memory.

`LeRobotDataset` loads every data file through `datasets.Dataset.from_parquet`, which first copies the whole
dataset into an Arrow cache on disk and maps it; mining and cutting need one pair's frames at a time. This
reader takes each episode's place from lerobot's own metadata (`LeRobotDatasetMetadata`: data chunk and file,
dataset_from_index / dataset_to_index) and reads only the parquet row groups that hold it (lerobot writes one
row group per saved episode), so what is resident is one episode's columns and the open files' footers.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lerobot_fork.errors import ForkError


class EpisodeReader:
    """Episodes of the LeRobotDataset at `root` (`meta`: its LeRobotDatasetMetadata, loaded when None).
    Keeps at most `max_open` parquet files open (least recently used closed first): an open file holds its
    footer, one entry per row group (about 35 MB for a 100 MB file of 5,000 low-dim episodes), so this bounds
    the reader's memory whatever the dataset's size. Two: a pair's two episodes (curate reads the pairs grouped by
    their two files, and everything else in episode order)."""

    def __init__(self, root: Path, meta=None, *, max_open: int = 2):
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        self.root = Path(root)
        self.meta = meta if meta is not None else LeRobotDatasetMetadata("local/source", root=self.root)
        episodes = self.meta.episodes
        self._from = episodes_column(episodes, "dataset_from_index", np.int64)  # [E]
        self._to = episodes_column(episodes, "dataset_to_index", np.int64)  # [E]
        chunk = episodes_column(episodes, "data/chunk_index", np.int64)
        file = episodes_column(episodes, "data/file_index", np.int64)
        self._chunk, self._file_index = chunk, file  # [E] each (a tuple an episode costs 70 B)
        self._file_start: dict = {}  # (chunk, file) -> global index of its first row
        keys, inverse = np.unique(np.stack([chunk, file], axis=1), axis=0, return_inverse=True)
        self._rank = inverse.reshape(-1).astype(np.int64)  # [E] the file's place in (chunk, file) order
        starts = np.full(len(keys), np.iinfo(np.int64).max, np.int64)
        np.minimum.at(starts, inverse.reshape(-1), self._from)
        for (c, f), start in zip(keys.tolist(), starts.tolist()):
            self._file_start[(c, f)] = start
        self._open: OrderedDict = OrderedDict()  # (chunk, file) -> (ParquetFile, row-group starts [G + 1])
        self._starts: dict = {}  # (chunk, file) -> row-group starts, kept when the file is closed (8 B a group)
        self._max_open = max_open

    @property
    def total_episodes(self) -> int:
        return len(self._from)

    def length(self, ep: int) -> int:
        return int(self._to[ep] - self._from[ep])

    def file_of(self, ep: int) -> tuple[int, int]:
        """(chunk, file) of the data file holding episode `ep`."""
        return int(self._chunk[ep]), int(self._file_index[ep])

    def file_rank(self, episodes) -> np.ndarray:
        """[n] int64 rank of the data file holding each of `episodes` in (chunk, file) order."""
        return self._rank[np.asarray(episodes, np.int64)]

    def path(self, ep: int) -> Path:
        chunk, file = self.file_of(ep)
        return self.root / self.meta.data_path.format(chunk_index=chunk, file_index=file)

    def table(self, ep: int, columns=None, stop: int | None = None) -> pa.Table:
        """Frames [0, stop) of episode `ep` (stop None: all) as an Arrow table of `columns` (None: all)."""
        if not 0 <= ep < len(self._from):
            raise ForkError(f"no episode {ep} (the dataset has {len(self._from)})", file=self.root, episode=ep)
        key = self.file_of(ep)
        handle, starts = self._file(key, ep)
        first = int(self._from[ep] - self._file_start[key])
        n = self.length(ep) if stop is None else min(int(stop), self.length(ep))
        last = first + n  # exclusive, rows of this file
        groups = np.flatnonzero((starts[:-1] < last) & (starts[1:] > first)).tolist()
        try:
            rows = handle.read_row_groups(groups, columns=None if columns is None else list(columns))
        except Exception as err:  # noqa: BLE001 - pyarrow's errors for a damaged file vary
            raise ForkError(f"damaged parquet file of the LeRobot dataset ({type(err).__name__}: "
                            f"{' '.join(str(err).split())[:200]})", file=self.path(ep), episode=ep) from None
        rows = rows.slice(first - int(starts[groups[0]]) if groups else 0, n)
        if rows.num_rows != n:
            raise ForkError(f"the data file holds {rows.num_rows} of the episode's {n} frames", file=self.path(ep),
                            episode=ep)
        return rows

    def arrays(self, ep: int, keys, stop: int | None = None, dtype=None) -> dict:
        """{key: [T, *shape]} numpy arrays of episode `ep` (fixed-size lists stacked)."""
        rows = self.table(ep, keys, stop)
        return {key: column_array(rows.column(key), dtype) for key in keys}

    def columns(self, ep: int, keys, stop: int | None = None, rows: pa.Table | None = None) -> np.ndarray:
        """Concatenation of the low-dim features `keys` of episode `ep` as float64 [T, sum D_k] (from `rows`,
        the episode's table, when given)."""
        rows = self.table(ep, keys, stop) if rows is None else rows
        return np.concatenate([column_array(rows.column(k), np.float64).reshape(rows.num_rows, -1) for k in keys],
                              axis=1)

    def close(self) -> None:
        self._open.clear()

    def _file(self, key, ep):
        if key in self._open:
            self._open.move_to_end(key)
            return self._open[key]
        path = self.path(ep)
        try:
            handle = pq.ParquetFile(path)
        except Exception as err:  # noqa: BLE001
            raise ForkError(f"damaged parquet file of the LeRobot dataset ({type(err).__name__}: "
                            f"{' '.join(str(err).split())[:200]})", file=path, episode=ep) from None
        starts = self._starts.get(key)
        if starts is None or len(starts) != handle.metadata.num_row_groups + 1:  # a reopened file: known already
            sizes = [handle.metadata.row_group(g).num_rows for g in range(handle.metadata.num_row_groups)]
            starts = self._starts[key] = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._open[key] = (handle, starts)
        while len(self._open) > self._max_open:
            self._open.popitem(last=False)
        return self._open[key]


def episodes_column(episodes, name: str, dtype=None):
    """One column of lerobot's `meta.episodes` (a `datasets.Dataset`): scalars as a numpy array, lists (tasks) as
    a Python list. Read through its Arrow table: `np.asarray(episodes[name])` iterates a `datasets` Column row
    by row (3 s per column at 20,000 episodes)."""
    table = getattr(episodes, "data", None)
    if table is None or getattr(episodes, "_indices", None) is not None:  # not a plain Dataset: its own indexing
        values = episodes[name]
        return list(values) if dtype is None else np.asarray(values, dtype)
    column = table.column(name)
    if pa.types.is_list(column.type) or pa.types.is_large_list(column.type):
        return column.to_pylist()
    out = column.to_numpy()  # read-only (Arrow's buffer)
    return out.copy() if dtype is None else out.astype(dtype)  # a writable copy: torch warns on read-only arrays


def column_array(column: pa.ChunkedArray, dtype=None) -> np.ndarray:
    """A numpy array of an Arrow column: fixed-size lists (lerobot's vector features) as [T, D], nested
    fixed-size lists as [T, D1, D2, ...], scalars as [T]."""
    column = column.combine_chunks()
    shape = [len(column)]
    values = column
    while pa.types.is_fixed_size_list(values.type):
        shape.append(values.type.list_size)
        values = values.flatten()
    out = values.to_numpy(zero_copy_only=False).reshape(shape)
    return out if dtype is None else out.astype(dtype, copy=False)
