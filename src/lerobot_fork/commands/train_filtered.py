"""`lerobot-fork train-filtered --filter.table=PATH ARGS`: lerobot-train ARGS on the frames a truncation table
keeps, without writing a curated copy (lerobot_fork.curation.train_hook). Example:

    lerobot-fork train-filtered --filter.table=DIR/meta/lerobot_fork_truncation.parquet \
        --dataset.repo_id=local/can --dataset.root=DIR --policy.type=act --policy.device=cpu \
        --policy.push_to_hub=false --steps=1000 --output_dir=OUT

--filter.missing=error|keep|drop: episodes the table does not list (default error).
--filter.stats=kept|source: normalization stats over the kept frames (default) or the source dataset's.
--filter.drop_n_last_frames=N: never sample the last N kept frames of an episode (default: the policy's own).
"""

from __future__ import annotations

from lerobot_fork.errors import ForkError
from lerobot_fork.plugins import add_forwarded_arguments

NAME = "train-filtered"
HELP = ("lerobot-train on the frames a truncation table keeps (no copy): --filter.table=PATH "
        "[--filter.missing=error|keep|drop] [--filter.stats=kept|source] [--filter.drop_n_last_frames=N], "
        "then lerobot-train's arguments")


def add_arguments(parser) -> None:
    add_forwarded_arguments(parser, "lerobot-train")


def run(args) -> int:
    from lerobot_fork.curation.train_hook import split_filter_args, train_with_filter

    options, rest = split_filter_args(list(args.lerobot_args))
    if "table" not in options:
        if any(a in ("--help", "-h") for a in rest):
            print(HELP)
            return 0
        raise ForkError("--filter.table=PATH is required (the truncation table, .parquet or .json)",
                        key="filter.table")
    drop = options.get("drop_n_last_frames")
    if drop is not None and not drop.isdigit():
        raise ForkError(f"--filter.drop_n_last_frames must be an integer >= 0, got {drop!r}",
                        key="filter.drop_n_last_frames")
    train_with_filter(rest, options["table"], missing=options.get("missing", "error"),
                      stats=options.get("stats", "kept"), drop_n_last_frames=None if drop is None else int(drop))
    return 0
