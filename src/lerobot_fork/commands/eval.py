"""`lerobot-fork eval ARGS`: LeRobot's `lerobot-eval ARGS` with the bc_rnn_gmm policy and robosuite_can env
registered. Example:

    lerobot-fork eval --policy.path=OUT/checkpoints/last/pretrained_model --env.type=robosuite_can \
        --env.env_args_path=DATASET_ROOT --eval.n_episodes=50 --eval.batch_size=2 --eval.use_async_envs=true \
        --policy.device=cpu --seed=1000 --output_dir=EVAL

With the runtime fork monitor (lerobot_fork.monitor; env robosuite_can), each episode's per-step scores and
alarm go to EVAL/monitor/episode_<seed>.json, and with stop_on_alarm an alarm ends the episode (stopped):

    lerobot-fork eval ... --monitor.library=LIB [--monitor.alpha=0.05] [--monitor.stop_on_alarm=true]
"""

from __future__ import annotations

from lerobot_fork.plugins import add_forwarded_arguments, run_lerobot_entry

NAME = "eval"
HELP = "lerobot-eval with lerobot-fork's plugins (policy bc_rnn_gmm, env robosuite_can) registered"


def add_arguments(parser) -> None:
    add_forwarded_arguments(parser, "lerobot-eval")


MONITOR_OPTIONS = {"library": "monitor_library", "alpha": "monitor_alpha", "stop_on_alarm": "monitor_stop_on_alarm",
                   "record_dir": "monitor_record_dir"}


def monitor_arguments(args: list[str]) -> list[str]:
    """lerobot-eval arguments with `--monitor.X=V` as the env config's `--env.monitor_X=V` (the record folder
    defaults to OUTPUT_DIR/monitor)."""
    from lerobot_fork.errors import ForkError

    out, monitor = [], {}
    for arg in args:
        if arg.startswith("--monitor."):
            name, sep, value = arg[len("--monitor."):].partition("=")
            if name not in MONITOR_OPTIONS or not sep:
                raise ForkError(f"unknown or valueless monitor option {arg!r}; known: "
                                f"{', '.join('--monitor.' + k + '=V' for k in MONITOR_OPTIONS)}")
            monitor[name] = value
        else:
            out.append(arg)
    if not monitor:
        return out
    if "library" not in monitor:
        raise ForkError("--monitor.* options need --monitor.library=DIR")
    output_dir = next((a.split("=", 1)[1] for a in args if a.startswith("--output_dir=")), None)
    if "record_dir" not in monitor and output_dir is not None:
        monitor["record_dir"] = f"{output_dir.rstrip('/')}/monitor"
    return out + [f"--env.{MONITOR_OPTIONS[k]}={v}" for k, v in monitor.items()]


def run(args) -> int:
    from lerobot.scripts.lerobot_eval import main

    return run_lerobot_entry("lerobot-eval", main, monitor_arguments(args.lerobot_args))
