"""Batched items for low-dim LeRobot datasets: `LeRobotDataset.__getitems__` (torch's batched-fetch protocol),
the same dicts as lerobot's own `__getitem__`, gathered for a whole batch from in-memory column tensors.

Why: lerobot 0.6.1 builds every item in Python (an Arrow row read, a list comprehension per window key, a pandas
lookup for the task): ~0.27 ms per item, 27 ms per batch of 100, more than BC-RNN-GMM's update (~23 ms, 2x128
LSTM, one core). torch's `DataLoader` calls `dataset.__getitems__(indices)` when the class defines it and collates
the list it returns; lerobot defines none. `batched_items()` adds one to `LeRobotDataset` for the duration of a
`with` block, and only when the installed lerobot's item path is the one mirrored here (`mirrored_lerobot()`:
the source of every lerobot method it reproduces, hashed); otherwise it logs why and leaves lerobot as it is
(correct, slower). tests/datasets/test_batched_items.py fails when lerobot changes one of those methods.

Mirrored (lerobot 0.6.1 `DatasetReader.get_item`): the row's columns as tensors; per delta-timestamp key the
window `clamp(index + delta, episode start, episode end - 1)` and `<key>_is_pad`; `task` from `meta.tasks`.
Datasets with cameras, language columns or image transforms, and a column that does not stack, keep lerobot's
per-item path (the batch is built with `dataset[i]`).
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import logging
from collections.abc import Iterator

log = logging.getLogger(__name__)

# sha256 of the source of each lerobot method whose behaviour `_gather` reproduces, for the lerobot versions
# whose item path was read and tested against (lerobot 0.6.1). A new lerobot with the same methods passes; a changed one fails.
MIRRORED_SOURCES = {
    "DatasetReader.get_item": "9a2e7319df2a8c3dbc25eb7141e7dfd64aacf4e085f99563deaf22000cc8c564",
    "DatasetReader._get_query_indices": "e101a2bd44ebc5b1d222c2f2a67ecc718636445e9084f16c0508176e755f5c85",
    "DatasetReader._query_hf_dataset": "336ace4535aca2dd49f3ec1169383df7b9210bd4972f60291c85d5bc66309837",
    "LeRobotDataset.__getitem__": "3ff9cc6c524d543e84223fcd7244a9a34d4be59330cc10654f39039c3208e301",
    "hf_transform_to_torch": "9cd552f68db899c9b19855de6ca10b564c621778b706cc1f47de80720a8e6369",
}


def _lerobot_sources() -> dict[str, str]:
    """sha256 of the source of each mirrored lerobot function, as installed."""
    from lerobot.datasets.dataset_reader import DatasetReader
    from lerobot.datasets.io_utils import hf_transform_to_torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    functions = {
        "DatasetReader.get_item": DatasetReader.get_item,
        "DatasetReader._get_query_indices": DatasetReader._get_query_indices,
        "DatasetReader._query_hf_dataset": DatasetReader._query_hf_dataset,
        "LeRobotDataset.__getitem__": LeRobotDataset.__getitem__,
        "hf_transform_to_torch": hf_transform_to_torch,
    }
    return {name: hashlib.sha256(inspect.getsource(f).encode()).hexdigest() for name, f in functions.items()}


def mirrored_lerobot() -> list[str]:
    """Why the batched path may not be used with the installed lerobot: [] when every mirrored method's source
    is the one read here and `LeRobotDataset` defines no `__getitems__` of its own."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    reasons = [f"lerobot's {name} changed (source sha256 {digest[:12]})"
               for name, digest in _lerobot_sources().items() if digest != MIRRORED_SOURCES[name]]
    own = LeRobotDataset.__dict__.get("__getitems__")
    if own is not None and not getattr(own, "_lerobot_fork", False):
        reasons.append("LeRobotDataset defines its own __getitems__")
    return reasons


class _Columns:
    """One reader's low-dim columns as tensors ([N, ...] each, the per-row tensors lerobot makes, stacked; read
    once through Arrow as numpy: ~0.1 s for 24k Can frames, where stacking lerobot's rows takes ~17 s) and the
    episode bounds, for batched windows."""

    def __init__(self, dataset, reader):
        import numpy as np
        import torch

        from lerobot_fork.datasets.episode_reader import episodes_column

        hf, meta = reader.hf_dataset, dataset.meta
        self.hf = hf
        self.columns = {key: _as_lerobot_tensor(values) for key, values in hf.with_format("numpy")[:].items()}
        episodes = meta.episodes
        self.ep_from = torch.as_tensor(episodes_column(episodes, "dataset_from_index", np.int64))  # [E]
        self.ep_to = torch.as_tensor(episodes_column(episodes, "dataset_to_index", np.int64))  # [E]
        self.tasks = list(meta.tasks.index)  # row i of meta.tasks is task index i (lerobot: tasks.iloc[i].name)
        self.to_relative = None
        if reader._absolute_to_relative_idx is not None:
            absolute = self.columns["index"]
            self.to_relative = torch.full((int(absolute.max()) + 1,), -1, dtype=torch.long)
            self.to_relative[absolute] = torch.arange(len(absolute))
        self.deltas = {key: torch.as_tensor(d, dtype=torch.long) for key, d in (reader.delta_indices or {}).items()}


def _as_lerobot_tensor(values):
    """A whole column as the tensors lerobot makes row by row (`torch.tensor` of each row's Python values:
    floats in torch's default dtype, integers int64, booleans bool), stacked: [N, ...]."""
    import numpy as np
    import torch

    values = np.asarray(values)
    if values.dtype.kind not in "biuf":
        raise TypeError(f"column of dtype {values.dtype} is not numeric")
    column = torch.from_numpy(np.ascontiguousarray(values))
    if column.is_floating_point():
        return column.to(torch.get_default_dtype())
    return column if column.dtype == torch.bool else column.to(torch.int64)


def _eligible(dataset, reader) -> bool:
    meta = dataset.meta
    return (not meta.camera_keys and not meta.video_keys and reader._image_transforms is None
            and not getattr(meta, "has_language_columns", False))


def _columns(dataset) -> _Columns | None:
    """The cached columns of `dataset` (built on first use, rebuilt if lerobot reloaded its table); None when
    the dataset must go through lerobot's per-item path."""
    reader = dataset._ensure_reader()
    if reader.hf_dataset is None:
        reader.load_and_activate()
    cache = getattr(reader, "_lerobot_fork_batched", None)
    if cache is not None and (cache is False or cache.hf is reader.hf_dataset):
        return cache or None
    try:
        cache = _Columns(dataset, reader) if _eligible(dataset, reader) else False
    except (KeyError, TypeError, IndexError, RuntimeError, ValueError):  # a column that does not stack
        cache = False
    reader._lerobot_fork_batched = cache
    return cache or None


def _gather(cols: _Columns, indices) -> list[dict]:
    """The items at relative `indices`, as lerobot's `get_item` builds them one by one."""
    import torch

    idx = torch.as_tensor(indices, dtype=torch.long)  # [B]
    rows = {key: col[idx] for key, col in cols.columns.items()}  # [B, ...]
    windows, padding = {}, {}
    if cols.deltas:
        absolute = rows["index"]
        episode = rows["episode_index"]
        start, end = cols.ep_from[episode, None], cols.ep_to[episode, None]  # [B, 1]
        for key, delta in cols.deltas.items():
            wanted = absolute[:, None] + delta[None]  # [B, T]
            query = torch.minimum(torch.maximum(wanted, start), end - 1)
            if cols.to_relative is not None:
                query = cols.to_relative[query]
            windows[key] = cols.columns[key][query]  # [B, T, ...]
            padding[f"{key}_is_pad"] = (wanted < start) | (wanted >= end)  # [B, T]
    merged = {**rows, **padding, **windows}  # lerobot's key order: row, padding, then windows replace row keys
    keys, per_item = list(merged), [value.unbind(0) for value in merged.values()]
    tasks = [cols.tasks[t] for t in rows["task_index"].tolist()]
    return [{**dict(zip(keys, values, strict=True)), "task": task}
            for values, task in zip(zip(*per_item, strict=True), tasks, strict=True)]


def _getitems(self, indices) -> list[dict]:
    """`LeRobotDataset.__getitems__` while `batched_items()` is active: [self[i] for i in indices], batched."""
    if self.writer is not None and not self._is_finalized:
        return [self[i] for i in indices]  # lerobot raises its own error
    cols = _columns(self)
    return [self[i] for i in indices] if cols is None else _gather(cols, list(indices))


_getitems._lerobot_fork = True


@contextlib.contextmanager
def batched_items() -> Iterator[bool]:
    """Inside the block, `LeRobotDataset` has `__getitems__` (batched low-dim items) if the installed lerobot's
    item path is the mirrored one; yields whether it was installed. Nested blocks install it once."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if getattr(LeRobotDataset.__dict__.get("__getitems__"), "_lerobot_fork", False):
        yield True  # an outer block installed it and removes it
        return
    reasons = mirrored_lerobot()
    if reasons:
        log.warning("batched low-dim items off, lerobot builds every item (%s)",
                        "; ".join(reasons))
        yield False
        return
    LeRobotDataset.__getitems__ = _getitems
    try:
        yield True
    finally:
        del LeRobotDataset.__getitems__
