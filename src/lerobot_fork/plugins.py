"""Register lerobot-fork's LeRobot plugins (the `bc_rnn_gmm` policy, the `robosuite_can` env) and run
LeRobot's own console entry points with them registered (`lerobot-fork train` / `lerobot-fork eval`).

LeRobot finds config subclasses through draccus registries filled at import time, and auto-imports only
distributions named `lerobot_policy_*` / `lerobot_env_*`. Call `register_plugins()` before parsing a LeRobot
config, or pass `--policy.discover_packages_path=lerobot_fork.policies` and
`--env.discover_packages_path=lerobot_fork.envs` to plain `lerobot-train` / `lerobot-eval`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator


def register_plugins() -> None:
    """Import the plugin modules so that `--policy.type=bc_rnn_gmm` and `--env.type=robosuite_can` resolve."""
    import lerobot_fork.envs.configs
    import lerobot_fork.policies.bc_rnn_gmm  # noqa: F401  (PreTrainedConfig "bc_rnn_gmm")


@contextlib.contextmanager
def cached_window_queries() -> Iterator[None]:
    """Inside this block, LeRobot datasets gather the delta-timestamp windows of low-dim features from in-memory
    column tensors; on leaving it, lerobot's own `DatasetReader._query_hf_dataset` is back (also on an error).

    lerobot 0.6.1's `DatasetReader._query_hf_dataset` reads every window through the Arrow table, about
    1 ms per key and item: a batch of 100 ten-frame low-dim windows costs ~0.4 s, ten times BC-RNN-GMM's
    update. The patched method builds, per reader and low-dim key, one tensor of the whole column (the same
    per-row tensors stacked once) and indexes it: the same values, dtypes and shapes. Image, video and string
    features are never cached (a decoded image column would not fit in memory): they, and a column that does
    not stack, go through lerobot's own method. Nested blocks install the patch once.
    """
    import torch
    from lerobot.datasets.dataset_reader import DatasetReader

    original = DatasetReader.__dict__["_query_hf_dataset"]
    if getattr(original, "_lerobot_fork_cached", False):  # an outer block installed it and will restore it
        yield
        return

    def query(self, query_indices: dict[str, list[int]]) -> dict:
        hf = self.hf_dataset
        cache = getattr(self, "_lerobot_fork_columns", None)
        if cache is None or cache[0] is not hf:
            cache = self._lerobot_fork_columns = (hf, {})
        columns, result, rest = cache[1], {}, {}
        for key, q_idx in query_indices.items():
            if key in self._meta.video_keys:
                continue
            if not _is_low_dim(self._meta.features.get(key)):
                rest[key] = q_idx
                continue
            if key not in columns:
                try:
                    columns[key] = torch.stack(hf[key][list(range(len(hf)))])  # [N, ...]
                except (KeyError, TypeError, IndexError, RuntimeError):
                    columns[key] = None  # lerobot's own method reads it
            if columns[key] is None:
                rest[key] = q_idx
                continue
            rows = (
                q_idx
                if self._absolute_to_relative_idx is None
                else [self._absolute_to_relative_idx[i] for i in q_idx]
            )
            result[key] = columns[key][rows]
        if rest:
            result.update(original(self, rest))
        return result

    query._lerobot_fork_cached = True
    DatasetReader._query_hf_dataset = query
    try:
        yield
    finally:
        DatasetReader._query_hf_dataset = original


def _is_low_dim(feature: dict | None) -> bool:
    """A feature whose column the cached queries may hold in memory: numbers, not images, videos or strings."""
    return feature is not None and feature.get("dtype") not in ("image", "video", "string")


def add_forwarded_arguments(parser: argparse.ArgumentParser, program: str) -> None:
    """Make a subcommand parser take every later argument verbatim, `--help` included, for `program`."""
    # argparse's REMAINDER cannot start with an option; with no prefix characters nothing is an option.
    parser.prefix_chars = "\x00"
    parser.add_argument(
        "lerobot_args",
        nargs=argparse.REMAINDER,
        metavar="ARGS",
        help=f"arguments for {program} (e.g. --policy.type=bc_rnn_gmm); `--help` shows {program}'s own help",
    )


def run_lerobot_entry(
    program: str, main: Callable[[], object], args: list[str], *, cached_windows: bool = True
) -> int:
    """Run `main`, a LeRobot entry point reading sys.argv, as `program ARGS` after `register_plugins()`, inside
    `cached_window_queries()` unless `cached_windows` is False; sys.argv and lerobot's method are restored after."""
    register_plugins()
    saved = sys.argv
    sys.argv = [program, *args]
    try:
        with cached_window_queries() if cached_windows else contextlib.nullcontext():
            main()
    finally:
        sys.argv = saved
    return 0
