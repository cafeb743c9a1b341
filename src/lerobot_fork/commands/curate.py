"""`lerobot-fork curate`: forks, truncation table, curated LeRobotDataset and report."""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_fork.core.config import PRESETS
from lerobot_fork.core.rules import RULES

NAME = "curate"
ROBOMIMIC_RULES = ("cop_prefix", "bc_all", "bc_success", "bc_success_equal_transitions", "midpoint_prefix",
                   "shuffled_prefix", "global_median_prefix", "mismatched_fork_prefix", "late+16")
HELP = "Mine the forks of a local LeRobotDataset's pairs and write a curated dataset, truncation table and report."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repo-id", required=True, help="repo id of the input dataset (read locally)")
    p.add_argument("--root", type=Path, required=True, help="local root of the input LeRobotDataset")
    p.add_argument("--output-repo-id", required=True)
    p.add_argument("--output-root", type=Path, required=True, help="folder for the curated dataset and report")
    p.add_argument("--rule", default="cop_prefix", help=f"curation rule: {', '.join(RULES)} or late+K")
    p.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="fork-miner preset")
    p.add_argument("--align", choices=["time", "dtw"], default=None, help="override the preset's alignment")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomized rules")
    p.add_argument("--on-bad-pair", choices=["error", "skip"], default="error",
                   help="a pair the miner cannot use: stop with an error, or skip it and list it in the report")
    p.add_argument("--max-pair-distance", type=float, default=1e-6,
                   help="initial-state distance above which episodes count as unpaired (no stored pair ids)")
    p.add_argument("--space", choices=["state", "latent", "hybrid"], default="state",
                   help="observation space of d_o and d_+ (latent/hybrid: frozen-encoder image latents)")
    p.add_argument("--encoder", default=None, help="encoder for --space latent/hybrid (e.g. random_conv, resnet18)")
    p.add_argument("--encoder-weights", default=None, help="local weights file of the encoder")
    p.add_argument("--cameras", nargs="+", default=None, help="camera feature keys to encode (default: all)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-quaternion-continuity", action="store_true",
                   help="mine on the raw quaternion columns (default: sign-continuous where the adapter declares them)")
    p.add_argument("--format", choices=["lerobot", "robomimic"], default="lerobot",
                   help="robomimic: also write a truncated HDF5 copy with one filter key per rule")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--no-report", action="store_true", help="skip the plots")


def run(args) -> int:
    from lerobot_fork.curation.curate import CurateConfig, curate

    config = CurateConfig(rule=args.rule, preset=args.preset, align=args.align, seed=args.seed,
                          max_pair_distance=args.max_pair_distance, on_bad_pair=args.on_bad_pair, space=args.space,
                          encoder=args.encoder, encoder_weights=args.encoder_weights,
                          cameras=tuple(args.cameras) if args.cameras else None, device=args.device,
                          quaternion_continuity=not args.no_quaternion_continuity)
    rules = ROBOMIMIC_RULES if args.format == "robomimic" else None
    result = curate(args.repo_id, args.root, args.output_repo_id, args.output_root, config,
                    overwrite=args.overwrite, report=not args.no_report, robomimic_rules=rules)
    s = result.summary
    print(f"curated {s['pairs']} pairs ({s['pairing']}), rule {s['rule']}: {s['episodes_out']} episodes, "
          f"{s['frames_out']} frames; kept fraction of failed transitions "
          f"{s['kept_fraction_of_failed']:.3f}; median fork time {s['median_fork_time']:.3f}")
    if "fork_error" in s:
        fe = s["fork_error"]
        print(f"against true forks: median |err| {fe['median_abs']:.1f}, within 8: {fe['within_8']:.2f}, "
              f"max {fe['max_abs']}")
    print(f"output: {result.output_root}  (report: {result.output_root / 'report'})")
    if rules:
        print(f"robomimic copy with filter keys {', '.join(rules)}: {result.output_root / 'robomimic' / 'curated.hdf5'}")
    return 0
