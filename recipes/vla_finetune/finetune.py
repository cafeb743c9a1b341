"""Fine-tune a VLA (SmolVLA or pi0) with LeRobot's `lerobot-train` on the frames a CoP-Miner truncation table
keeps: success demonstrations whole, failures cut to their pre-fork prefix, read through the no-copy filter
(lerobot_fork.curation.train_hook.train_with_filter). See README.md.

    python recipes/vla_finetune/finetune.py --policy smolvla --repo-id local/can --dataset-root DIR \
        --table DIR_CURATED/meta/lerobot_fork_truncation.parquet --output-dir outputs/vla/smolvla [-- ARGS]

ARGS after `--` go to lerobot-train verbatim (e.g. --rename_map='{...}', --policy.optimizer_lr=...).
`--policy act-smoke` runs the same data path with a tiny ACT on CPU: the smoke test, since VLA weights cannot
be fetched where this project is tested.
"""

from __future__ import annotations

import argparse
import shlex
import sys

# The lerobot-train arguments of each policy. The VLA settings are starting points from the policies' own
# fine-tuning examples (lerobot 0.6.1 docstrings), not tuned here.
POLICIES = {
    "smolvla": {
        "weights": "lerobot/smolvla_base",  # a hub id or a local folder with config.json + model.safetensors
        "device": "cuda",
        "batch_size": 64,
        "steps": 20_000,
        "args": [],
    },
    "pi0": {
        "weights": "lerobot/pi0_base",
        "device": "cuda",
        "batch_size": 32,
        "steps": 30_000,
        "args": ["--policy.dtype=bfloat16", "--policy.gradient_checkpointing=true"],
    },
    # The smoke test: a tiny ACT from scratch, state-only, CPU. Same entry point, same filter, same sampler.
    "act-smoke": {
        "weights": None,
        "device": "cpu",
        "batch_size": 4,
        "steps": 3,
        "args": ["--policy.type=act", "--policy.dim_model=64", "--policy.n_heads=2", "--policy.dim_feedforward=128",
                 "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=10",
                 "--policy.n_action_steps=10"],
    },
}


def lerobot_train_args(args: argparse.Namespace) -> list[str]:
    """The lerobot-train argument list this run uses (printed, so a reader can rerun it)."""
    preset = POLICIES[args.policy]
    weights = args.weights or preset["weights"]
    out = [f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.dataset_root}"]
    if weights is not None:
        out.append(f"--policy.path={weights}")
    out += [
        *preset["args"],
        f"--policy.device={args.device or preset['device']}",
        "--policy.push_to_hub=false",
        f"--batch_size={args.batch_size or preset['batch_size']}",
        f"--steps={args.steps or preset['steps']}",
        f"--num_workers={args.num_workers}",
        f"--seed={args.seed}",
        f"--output_dir={args.output_dir}",
        f"--job_name={args.job_name or 'vla_finetune_' + args.policy}",
        f"--save_checkpoint={'true' if args.save_checkpoint else 'false'}",
        "--wandb.enable=false",
        *args.lerobot_args,
    ]
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", choices=sorted(POLICIES), required=True)
    p.add_argument("--repo-id", required=True, help="the source dataset's repo id (e.g. local/can)")
    p.add_argument("--dataset-root", required=True, help="the source LeRobotDataset folder (not the curated copy)")
    p.add_argument("--table", required=True, help="truncation table, .parquet or .json (lerobot-fork curate)")
    p.add_argument("--output-dir", required=True, help="lerobot-train's output folder (must not exist)")
    p.add_argument("--weights", help="pretrained policy (hub id or local folder); default: the policy's base model")
    p.add_argument("--device", help="default: cuda for VLAs, cpu for act-smoke")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--steps", type=int)
    p.add_argument("--num-workers", type=int, default=0)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--job-name")
    p.add_argument("--save-checkpoint", action="store_true", help="save checkpoints (default off)")
    p.add_argument("--missing", choices=["error", "keep", "drop"], default="error",
                   help="episodes the table does not list")
    p.add_argument("--drop-n-last-frames", type=int,
                   help="never sample the last N kept frames of an episode (default: the policy's own; see README)")
    p.add_argument("--stats", choices=["kept", "source"], default="kept",
                   help="normalization stats over the kept frames (as the curated copy has) or the source's")
    args = p.parse_args(argv)
    args.lerobot_args = extra
    return args


def main(argv: list[str] | None = None) -> int:
    from lerobot_fork.curation.train_hook import train_with_filter

    args = parse_args(argv)
    train_args = lerobot_train_args(args)
    drop = [] if args.drop_n_last_frames is None else [f"--filter.drop_n_last_frames={args.drop_n_last_frames}"]
    print("lerobot-fork train-filtered " + shlex.join([f"--filter.table={args.table}",
                                                      f"--filter.missing={args.missing}",
                                                      f"--filter.stats={args.stats}", *drop, *train_args]),
          flush=True)
    session = train_with_filter(train_args, args.table, missing=args.missing, stats=args.stats,
                                drop_n_last_frames=args.drop_n_last_frames)
    data = session.train_dataset
    print(f"trained on {data.num_frames} of {data.dataset.num_frames} frames "
          f"({data.num_episodes} episode copies of {data.dataset.num_episodes} episodes)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
