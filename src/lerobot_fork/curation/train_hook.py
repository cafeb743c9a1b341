"""Run LeRobot's own `lerobot-train` on a `FilteredDataset` (the no-copy curated route).

lerobot 0.6.1 has no dataset hook in `lerobot-train`: `lerobot.scripts.lerobot_train.train` builds its datasets
with `make_train_eval_datasets(cfg)` and its sampler with `EpisodeAwareSampler(meta.episodes bounds, ...)`, both
names looked up in that module at call time. `filtered_training(table)` swaps those two names for the duration of
a `with` block:

- the datasets lerobot builds (train and, with `--dataset.eval_split`, eval) are wrapped in
  `FilteredDataset(dataset, table, missing=..., stats=...)`, so the policy, its normalizer (`dataset.meta.stats`,
  recomputed over the kept frames by default) and the logs see the filtered set;
- the sampler becomes `FilteredEpisodeSampler` over the filtered train set with lerobot's own arguments
  (`drop_n_last_frames` of the policy, shuffle, seed), so episode ends are the new ends and resume still works.

Everything else (config parsing, policy, optimizer, accelerate, checkpoints) is lerobot-train's; the Python
entry point also runs it inside `lerobot_fork.datasets.batched_items.batched_items()` (low-dim batches from
memory, `FilteredDataset.__getitems__` passing each batch through them; lerobot as it was afterwards). Entry points:
`train_with_filter(cfg_args, table_path)` in Python, `lerobot-fork train-filtered --filter.table=PATH ARGS` on
the command line (ARGS are lerobot-train's), and recipes/vla_finetune/finetune.py.

The other route is the curated dataset `lerobot-fork curate` writes (physically truncated, plain lerobot-train).
Not supported here: `--dataset.streaming=true` (no random access to wrap) and `--max_eval_samples` (ignored: the
filtered eval set has no `hf_dataset`, so lerobot evaluates on all of it).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from lerobot_fork.curation.filter import (
    MISSING_POLICIES,
    STATS_POLICIES,
    FilteredDataset,
    FilteredEpisodeSampler,
    describe,
    load_truncation_table,
    validate_truncation_table,
)
from lerobot_fork.errors import ForkError

logger = logging.getLogger(__name__)
FILTER_PREFIX = "--filter."
FILTER_OPTIONS = ("table", "missing", "stats", "drop_n_last_frames")


@dataclass
class FilterSession:
    """What one `filtered_training` block built (for logs and tests)."""

    table: pd.DataFrame
    missing: str = "error"
    stats: str = "kept"
    drop_n_last_frames: int | None = None
    train_dataset: FilteredDataset | None = None
    eval_dataset: FilteredDataset | None = None
    samplers: list = field(default_factory=list)


@contextlib.contextmanager
def filtered_training(table: pd.DataFrame | str | Path, *, missing: str = "error", stats: str = "kept",
                      drop_n_last_frames: int | None = None) -> Iterator[FilterSession]:
    """Inside this block, `lerobot.scripts.lerobot_train.train` trains on `FilteredDataset(..., table)` with a
    `FilteredEpisodeSampler` (see the module doc). The table is read and validated on entry.

    drop_n_last_frames: never sample the last N kept frames of an episode as the current frame (the larger of
    this and the policy's own `drop_n_last_frames`). For policies whose loss does not mask `action_is_pad`
    (pi0 / pi05 in lerobot 0.6.1, Diffusion by default), N = chunk_size - 1 keeps padded chunk positions out
    of the loss altogether, at the cost of the last frames before each cut as chunk starts."""
    from lerobot.scripts import lerobot_train

    if missing not in MISSING_POLICIES:
        raise ForkError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}", key="filter.missing")
    if stats not in STATS_POLICIES:
        raise ForkError(f"stats must be one of {STATS_POLICIES}, got {stats!r}", key="filter.stats")
    if drop_n_last_frames is not None and (isinstance(drop_n_last_frames, bool) or
                                           not isinstance(drop_n_last_frames, int) or drop_n_last_frames < 0):
        raise ForkError(f"drop_n_last_frames must be an integer >= 0, got {drop_n_last_frames!r}",
                        key="filter.drop_n_last_frames")
    table = load_truncation_table(table) if isinstance(table, (str, Path)) else validate_truncation_table(table)
    session = FilterSession(table=table, missing=missing, stats=stats, drop_n_last_frames=drop_n_last_frames)
    make_datasets = lerobot_train.make_train_eval_datasets

    def make_filtered_datasets(cfg):
        if cfg.dataset.streaming:
            raise ForkError("the filter needs a map-style dataset; drop --dataset.streaming=true",
                            key="dataset.streaming")
        train_set, eval_set = make_datasets(cfg)
        session.train_dataset = FilteredDataset(train_set, table, missing=missing, stats=stats)
        logger.info("lerobot-fork filter: %s", describe(session.train_dataset))
        if eval_set is not None:
            session.eval_dataset = FilteredDataset(eval_set, table, missing=missing, stats=stats)
        return session.train_dataset, session.eval_dataset

    def make_sampler(dataset_from_indices, dataset_to_indices, episode_indices_to_use=None, drop_n_first_frames=0,
                     drop_n_last_frames=0, shuffle=False, seed=0, absolute_to_relative_idx=None):
        # lerobot passes the wrapped episodes' bounds; the filtered set defines its own.
        if session.train_dataset is None:
            raise ForkError("lerobot-train built a sampler before its dataset; this lerobot version is not supported")
        drop_last = max(drop_n_last_frames or 0, session.drop_n_last_frames or 0)
        sampler = FilteredEpisodeSampler(session.train_dataset, drop_n_first_frames=drop_n_first_frames,
                                         drop_n_last_frames=drop_last, shuffle=shuffle, seed=seed)
        session.samplers.append(sampler)
        return sampler

    saved = lerobot_train.make_train_eval_datasets, lerobot_train.EpisodeAwareSampler
    lerobot_train.make_train_eval_datasets, lerobot_train.EpisodeAwareSampler = make_filtered_datasets, make_sampler
    try:
        yield session
    finally:
        lerobot_train.make_train_eval_datasets, lerobot_train.EpisodeAwareSampler = saved


def train_with_filter(cfg_args: list[str], table_path: pd.DataFrame | str | Path, *, missing: str = "error",
                      stats: str = "kept", drop_n_last_frames: int | None = None) -> FilterSession:
    """`lerobot-train CFG_ARGS` (with lerobot-fork's plugins registered) on the frames `table_path` keeps, e.g.
    `train_with_filter(["--dataset.repo_id=local/can", "--dataset.root=DIR", "--policy.type=act",
    "--policy.device=cpu", "--steps=3", "--output_dir=OUT"], "CURATED/meta/lerobot_fork_truncation.parquet")`.
    Returns the session (the filtered datasets and sampler lerobot-train used)."""
    from lerobot.scripts.lerobot_train import main

    from lerobot_fork.plugins import run_lerobot_entry

    with filtered_training(table_path, missing=missing, stats=stats,
                           drop_n_last_frames=drop_n_last_frames) as session:
        run_lerobot_entry("lerobot-train", main, list(cfg_args))
    return session


def split_filter_args(args: list[str]) -> tuple[dict[str, str], list[str]]:
    """Take `--filter.table=PATH`, `--filter.missing=...`, `--filter.stats=...`, `--filter.drop_n_last_frames=N`
    (or `--filter.X VALUE`) out of a lerobot-train argument list. Returns ({option: value}, the remaining arguments).

    >>> split_filter_args(["--filter.table=t.parquet", "--steps=3", "--filter.missing", "keep"])
    ({'table': 't.parquet', 'missing': 'keep'}, ['--steps=3'])
    """
    options, rest, k = {}, [], 0
    while k < len(args):
        arg = args[k]
        if arg.startswith(FILTER_PREFIX):
            name, has_value, value = arg[len(FILTER_PREFIX):].partition("=")
            if name not in FILTER_OPTIONS:
                raise ForkError(f"unknown option {arg.split('=')[0]}; known: "
                                f"{', '.join(FILTER_PREFIX + o for o in FILTER_OPTIONS)}")
            if not has_value:
                if k + 1 >= len(args):
                    raise ForkError(f"{arg} needs a value", key=arg)
                k += 1
                value = args[k]
            options[name] = value
        else:
            rest.append(arg)
        k += 1
    return options, rest
