"""`lerobot-fork eval ARGS`: LeRobot's `lerobot-eval ARGS` with the bc_rnn_gmm policy and robosuite_can env
registered. Example:

    lerobot-fork eval --policy.path=OUT/checkpoints/last/pretrained_model --env.type=robosuite_can \
        --env.env_args_path=DATASET_ROOT --eval.n_episodes=50 --eval.batch_size=2 --eval.use_async_envs=true \
        --policy.device=cpu --seed=1000 --output_dir=EVAL
"""

from __future__ import annotations

from lerobot_fork.plugins import add_forwarded_arguments, run_lerobot_entry

NAME = "eval"
HELP = "lerobot-eval with lerobot-fork's plugins (policy bc_rnn_gmm, env robosuite_can) registered"


def add_arguments(parser) -> None:
    add_forwarded_arguments(parser, "lerobot-eval")


def run(args) -> int:
    from lerobot.scripts.lerobot_eval import main

    return run_lerobot_entry("lerobot-eval", main, args.lerobot_args)
