"""Register lerobot-fork's LeRobot plugins (the `bc_rnn_gmm` policy, the `robosuite_can` env) and run
LeRobot's own console entry points with them registered (`lerobot-fork train` / `lerobot-fork eval`).

LeRobot finds config subclasses through draccus registries filled at import time, and auto-imports only
distributions named `lerobot_policy_*` / `lerobot_env_*`. Call `register_plugins()` before parsing a LeRobot
config, or pass `--policy.discover_packages_path=lerobot_fork.policies` and
`--env.discover_packages_path=lerobot_fork.envs` to plain `lerobot-train` / `lerobot-eval`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable


def register_plugins() -> None:
    """Import the plugin modules so that `--policy.type=bc_rnn_gmm` and `--env.type=robosuite_can` resolve."""
    import lerobot_fork.envs.configs
    import lerobot_fork.policies.bc_rnn_gmm  # noqa: F401  (PreTrainedConfig "bc_rnn_gmm")


def use_cached_window_queries() -> None:
    """Make LeRobot datasets gather delta-timestamp windows from in-memory column tensors.

    lerobot 0.6.1's `DatasetReader._query_hf_dataset` reads every window through the Arrow table, about
    1 ms per key and item: a batch of 100 ten-frame low-dim windows costs ~0.4 s, ten times BC-RNN-GMM's
    update. The patched method builds, per reader and key, one tensor of the whole column (the same
    per-row tensors stacked once) and indexes it: the same values, dtypes and shapes. Video keys and
    anything unexpected go through the original method. Idempotent.
    """
    import torch
    from lerobot.datasets.dataset_reader import DatasetReader

    original = DatasetReader._query_hf_dataset
    if getattr(original, "_lerobot_fork_cached", False):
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
            if key not in columns:
                try:
                    columns[key] = torch.stack(hf[key][list(range(len(hf)))])  # [N, ...]
                except (KeyError, TypeError, IndexError, RuntimeError):
                    columns[key] = None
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
    query._lerobot_fork_original = original
    DatasetReader._query_hf_dataset = query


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
    """Run `main`, a LeRobot entry point reading sys.argv, as `program ARGS` after `register_plugins()`
    (and `use_cached_window_queries()` unless `cached_windows` is False)."""
    register_plugins()
    if cached_windows:
        use_cached_window_queries()
    saved = sys.argv
    sys.argv = [program, *args]
    try:
        main()
    finally:
        sys.argv = saved
    return 0
