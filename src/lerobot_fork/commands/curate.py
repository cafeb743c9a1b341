"""`lerobot-fork curate`: forks, truncation table, curated LeRobotDataset and report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lerobot_fork.core.config import DEFAULT_LATENT_PRESET, DEFAULT_PRESET, PRESETS
from lerobot_fork.core.rules import RULES, canonical_rule
from lerobot_fork.curation.pairs import PAIRINGS

NAME = "curate"
ROBOMIMIC_RULES = ("cop_prefix", "bc_all", "bc_success", "bc_success_equal_transitions", "midpoint_prefix",
                   "shuffled_prefix", "global_median_prefix", "mismatched_fork_prefix", "late+16")
HELP = "Mine the forks of any LeRobotDataset's success/failure pairs and write a curated dataset, truncation table and report."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repo-id", required=True,
                   help="repo id of the input dataset: read from --root, else from lerobot's cache "
                        "(HF_LEROBOT_HOME/<repo id>, or an earlier hub download), else downloaded when online")
    p.add_argument("--root", type=Path, default=None, help="local root of the input LeRobotDataset (optional)")
    p.add_argument("--output-repo-id", required=True)
    p.add_argument("--output-root", type=Path, required=True, help="folder for the curated dataset and report")
    p.add_argument("--rule", type=_rule, default="cop_prefix",
                   help=f"curation rule: {', '.join(RULES)} or late+K (K an integer >= 0)")
    p.add_argument("--preset", default=None, choices=sorted(PRESETS),
                   help=f"fork detector preset (default {DEFAULT_PRESET}, {DEFAULT_LATENT_PRESET} with --space latent or hybrid; "
                        "paper: the paper's rule as published)")
    p.add_argument("--align", choices=["time", "dtw"], default=None, help="override the preset's alignment")
    p.add_argument("--chunk", type=_positive, default=None,
                   help="H, action-chunk length of d_a (override the preset's; VLA heads: SmolVLA/pi0 50, ACT 100)")
    p.add_argument("--future", type=_non_negative, default=None, help="Delta, future offset of d_+ (override)")
    p.add_argument("--min-prefix", type=_non_negative, default=None, help="shortest failure prefix kept (override)")
    p.add_argument("--seed", type=int, default=0, help="seed of the randomized rules")
    p.add_argument("--labels", default=None,
                   help="outcome labels file (CSV, JSON or parquet: episode_index, success[, pair_id]); wins over "
                        "the dataset's own labels")
    p.add_argument("--success-from", default=None,
                   help="label source by name: labels | next.success | next.reward | reward>=X | episodes[:COLUMN] "
                        "| sidecar (default: the first that exists, in that order)")
    p.add_argument("--pairing", choices=list(PAIRINGS), default="auto",
                   help="auto: stored pair ids, else initial states (one-to-one); ids; initial; nearest: each "
                        "failure with its nearest success (logs without exact resets)")
    p.add_argument("--max-pair-distance", type=float, default=None,
                   help="initial-state distance above which episodes count as unpaired (default: half the median "
                        "nearest-neighbour distance among the successes' initial states)")
    p.add_argument("--on-bad-pair", choices=["error", "skip"], default="error",
                   help="a pair the miner cannot use: stop with an error, or skip it and list it in the report")
    p.add_argument("--state-keys", nargs="+", default=None,
                   help="observation features to mine (default observation.state and observation.environment_state)")
    p.add_argument("--action-keys", nargs="+", default=None, help="action features (default action)")
    p.add_argument("--quaternion-columns", nargs="*", default=None, metavar="FEATURE:INDEX",
                   help="first columns of 4-column quaternion blocks (default: from the dataset's feature names)")
    p.add_argument("--discrete-action-columns", nargs="*", default=None, metavar="FEATURE:INDEX",
                   help="action columns that are discrete commands (default: <= 3 distinct values)")
    p.add_argument("--space", choices=["state", "latent", "hybrid"], default="state",
                   help="observation space of d_o and d_+ (latent/hybrid: frozen-encoder image latents)")
    p.add_argument("--encoder", default=None, help="encoder for --space latent/hybrid (e.g. random_conv, resnet18)")
    p.add_argument("--encoder-weights", default=None, help="local weights file of the encoder")
    p.add_argument("--cameras", nargs="+", default=None, help="camera feature keys to encode (default: all)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-quaternion-continuity", action="store_true",
                   help="mine on the raw quaternion columns (default: the quaternion blocks made sign-continuous)")
    p.add_argument("--format", choices=["lerobot", "robomimic"], default="lerobot",
                   help="robomimic: also write a truncated HDF5 copy with one filter key per rule")
    p.add_argument("--no-source-check", action="store_true",
                   help="--format robomimic: export even if the source HDF5 no longer has the sha256 recorded at "
                        "conversion (the export may then differ from the LeRobot dataset)")
    p.add_argument("--push-to-hub", action="store_true",
                   help="push the curated dataset as --output-repo-id with lerobot's push_to_hub")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output")
    p.add_argument("--no-report", action="store_true", help="skip the plots")
    p.add_argument("--engine", choices=["local", "ray"], default="local",
                   help="local: this process, memory bounded by one batch of pairs; ray: Ray Data (pip install "
                        "'lerobot-fork[ray]'), same table and frames (docs/scale_out.md)")
    p.add_argument("--ray-address", default=None,
                   help="--engine ray: address of a running cluster (`ray start --head` prints it; default: a local "
                        "cluster started for this run)")
    p.add_argument("--workers", type=_positive, default=None,
                   help="--engine ray: actors per stage (default: the cluster's CPUs)")


def _rule(text: str) -> str:
    from lerobot_fork.errors import ForkError

    try:
        return canonical_rule(text)
    except ForkError as err:
        raise argparse.ArgumentTypeError(str(err).removeprefix("key rule: ")) from None


def _positive(text: str) -> int:
    value = _non_negative(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _non_negative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def run(args) -> int:
    from lerobot_fork.curation.curate import CurateConfig, curate

    tup = lambda v: tuple(v) if v is not None else None
    config = CurateConfig(rule=args.rule, preset=args.preset, align=args.align, chunk=args.chunk,
                          future=args.future, min_prefix=args.min_prefix, seed=args.seed, labels=args.labels,
                          success_from=args.success_from, pairing=args.pairing,
                          max_pair_distance=args.max_pair_distance, on_bad_pair=args.on_bad_pair, space=args.space,
                          encoder=args.encoder, encoder_weights=args.encoder_weights,
                          cameras=tup(args.cameras), device=args.device,
                          quaternion_continuity=not args.no_quaternion_continuity, state_keys=tup(args.state_keys),
                          action_keys=tup(args.action_keys), quaternion_columns=tup(args.quaternion_columns),
                          discrete_action_columns=tup(args.discrete_action_columns))
    rules = ROBOMIMIC_RULES if args.format == "robomimic" else None
    result = curate(args.repo_id, args.root, args.output_repo_id, args.output_root, config,
                    overwrite=args.overwrite, report=not args.no_report, robomimic_rules=rules,
                    push_to_hub=args.push_to_hub, source_check=not args.no_source_check, engine=args.engine,
                    ray_address=args.ray_address, workers=args.workers)
    s = result.summary
    for line in s.get("warnings", []):
        print(f"warning: {line}", file=sys.stderr)
    print(f"curated {s['pairs']} pairs ({s['pairing']}), rule {s['rule']}: {s['episodes_out']} episodes, "
          f"{s['frames_out']} frames; kept fraction of failed transitions "
          f"{s['kept_fraction_of_failed']:.3f}; median fork time {s['median_fork_time']:.3f}")
    print(f"labels from {s['labels']['source']} ({s['labels']['successes']} successes, "
          f"{s['labels']['failures']} failures)")
    if "fork_error" in s:
        fe = s["fork_error"]
        print(f"against true forks: median |err| {fe['median_abs']:.1f}, within 8: {fe['within_8']:.2f}, "
              f"max {fe['max_abs']}; late by > 8: {fe['late_8']:.2f} (worst +{fe['worst_late']}), worst early "
              f"{fe['worst_early']}; pre-fork frames kept {fe['kept_prefork']:.2f}")
    print(f"output: {result.output_root}  (report: {result.output_root / 'report'})")
    if rules:
        print(f"robomimic copy with filter keys {', '.join(rules)}: {result.output_root / 'robomimic' / 'curated.hdf5'}")
    if args.push_to_hub:
        print(f"pushed to the hub as {args.output_repo_id}")
    return 0
