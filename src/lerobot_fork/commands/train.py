"""`lerobot-fork train ARGS`: LeRobot's `lerobot-train ARGS` with the bc_rnn_gmm policy and robosuite_can
env registered, and low-dim batches gathered from memory (`lerobot_fork.datasets.batched_items`, for the run: the
same batches as lerobot builds item by item, in ~1/20 of the data time; benchmarks/bench_train.py).
Example (robomimic's BC-RNN-GMM settings; the batch size is the trainer's):

    lerobot-fork train --dataset.repo_id=local/can --dataset.root=DIR --policy.type=bc_rnn_gmm \
        --policy.device=cpu --policy.push_to_hub=false --batch_size=100 --steps=30000 --output_dir=OUT
"""

from __future__ import annotations

from lerobot_fork.plugins import add_forwarded_arguments, run_lerobot_entry

NAME = "train"
HELP = "lerobot-train with lerobot-fork's plugins (policy bc_rnn_gmm, env robosuite_can) registered"


def add_arguments(parser) -> None:
    add_forwarded_arguments(parser, "lerobot-train")


def run(args) -> int:
    from lerobot.scripts.lerobot_train import main

    return run_lerobot_entry("lerobot-train", main, args.lerobot_args)
