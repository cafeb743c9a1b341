"""Fork accuracy in latent vs state vs hybrid observation space, on the same generated image pairs.

Pairs come from `write_visual_pairs` (a 2-D carry task; the failure turns away and tosses the object at a
known step). Two datasets with the same seed: the low-dim state holds agent and object ("full state"), or
the agent only ("proprio state", the object is then only in the images). Mined with the paper rule and with
the action term off (d_o and d_+ only, which isolates what the observation space contributes). Error =
mined tau_f - planted fork; "within H" uses the chunk length H = 8.

Encoders: the seeded random conv net; ResNet-18 with ImageNet weights only if its file is at hand (it cannot
be fetched here), optionally a randomly initialised ResNet-18 (`--random-resnet`, not a pretrained encoder).

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_latent_forks.py --pairs 40
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_fork.core import MinerConfig, mine_pairs
from lerobot_fork.errors import ForkError
from lerobot_fork.latent import episode_actions, episode_observations, get_encoder, open_dataset
from lerobot_fork.latent.synthetic_images import write_visual_pairs

CONFIGS = {"paper": MinerConfig(), "no action term": MinerConfig(use_action=False)}


def errors(obs, act, pairs, config):
    forks = mine_pairs([(obs[p.success_episode], act[p.success_episode], obs[p.failure_episode],
                         act[p.failure_episode]) for p in pairs], config)
    return np.asarray(forks.tau_f) - np.array([p.fork for p in pairs])


def encoders(args):
    out = [("random_conv", get_encoder("random_conv", seed=0))]
    try:
        out.append(("resnet18 ImageNet", get_encoder("resnet18", image_size=args.resnet_size)))
    except ForkError as err:
        print(f"resnet18 ImageNet: skipped ({err})")
    if args.random_resnet:
        out.append(("resnet18 random init", get_encoder("resnet18", image_size=args.resnet_size, random_init=True)))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--image-size", type=int, default=64, help="side of the generated frames")
    parser.add_argument("--resnet-size", type=int, default=84, help="ResNet network input side")
    parser.add_argument("--random-resnet", action="store_true", help="also a randomly initialised ResNet-18")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    encs = encoders(args)
    workdir = Path(tempfile.mkdtemp(prefix="bench_latent_forks_"))
    rows = []
    try:
        for label, object_state in (("full state", True), ("proprio state", False)):
            root = workdir / label.replace(" ", "_")
            start = time.perf_counter()
            _, pairs = write_visual_pairs(root, args.pairs, steps=args.steps, image_size=args.image_size,
                                          seed=args.seed, object_state=object_state)
            print(f"{label}: {args.pairs} pairs x {args.steps} steps, {args.image_size}px, "
                  f"written in {time.perf_counter() - start:.1f} s")
            act = episode_actions(open_dataset(root), range(2 * args.pairs))
            spaces = [("state", episode_observations(root, progress=False))]
            for name, enc in encs:
                spaces.append((f"latent {name}", episode_observations(root, space="latent", encoder=enc,
                                                                      progress=False)))
                spaces.append((f"hybrid {name}", episode_observations(root, space="hybrid", encoder=enc,
                                                                      progress=False)))
            for space, obs in spaces:
                for cname, config in CONFIGS.items():
                    err = errors(obs, act, pairs, config)
                    rows.append((label, space, cname, np.median(np.abs(err)), np.mean(np.abs(err) <= 4),
                                 np.mean(np.abs(err) <= config.chunk), np.mean(err), np.abs(err).max()))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    print("\n| dataset state | space | rule | median abs err | within 4 | within 8 | mean err | max abs err |")
    print("|---|---|---|---|---|---|---|---|")
    for label, space, cname, med, w4, w8, mean, worst in rows:
        print(f"| {label} | {space} | {cname} | {med:.1f} | {w4:.0%} | {w8:.0%} | {mean:+.1f} | {worst} |")


if __name__ == "__main__":
    main()
