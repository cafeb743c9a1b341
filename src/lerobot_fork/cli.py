"""`lerobot-fork` console script. Thin: each subcommand lives in `lerobot_fork.commands.<module>`, which
defines NAME, HELP, `add_arguments(parser)` and `run(args) -> int`, and calls one library function."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from lerobot_fork import __version__, commands
from lerobot_fork.errors import ForkError, os_error_message


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lerobot-fork",
        description="Mine behavioural forks in paired success/failure demonstrations (CoP-Miner) "
        "and curate LeRobot datasets to their safe pre-fork prefixes.",
    )
    parser.add_argument("--version", action="version", version=f"lerobot-fork {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Bad input (ForkError) and I/O failures (OSError: disk full, read-only, no
    permission, a file in the way) end in one line `lerobot-fork <cmd>: error: ...` and exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ForkError as err:
        message = str(err)
    except OSError as err:
        message = os_error_message(err)
    print(f"lerobot-fork {args.command}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
