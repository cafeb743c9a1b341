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
from collections.abc import Callable


def register_plugins() -> None:
    """Import the plugin modules so that `--policy.type=bc_rnn_gmm` and `--env.type=robosuite_can` resolve."""
    import lerobot_fork.envs.configs
    import lerobot_fork.policies.bc_rnn_gmm  # noqa: F401  (PreTrainedConfig "bc_rnn_gmm")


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
    program: str, main: Callable[[], object], args: list[str], *, batched: bool = True
) -> int:
    """Run `main`, a LeRobot entry point reading sys.argv, as `program ARGS` after `register_plugins()`, inside
    `lerobot_fork.datasets.batched_items.batched_items()` (batched low-dim items) unless `batched` is False;
    sys.argv and `LeRobotDataset` are as they were afterwards."""
    from lerobot_fork.datasets.batched_items import batched_items

    register_plugins()
    saved = sys.argv
    sys.argv = [program, *args]
    try:
        with batched_items() if batched else contextlib.nullcontext():
            main()
    finally:
        sys.argv = saved
    return 0
