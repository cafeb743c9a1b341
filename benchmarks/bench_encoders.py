"""Encoding throughput of the frozen encoders on CPU, and cold vs warm (latent cache hit) observation
building plus mining, side by side in one run.

1. Model throughput: `FrozenEncoder.encode` on in-memory uint8 frames, batch 64: ResNet-18 at 84x84 and
   224x224 network input and the random conv encoder. ResNet-18 is randomly initialised when no ImageNet
   weights are at hand (none can be fetched here): throughput does not depend on the weight values.
2. End to end on a generated image dataset (`write_visual_pairs`, 84x84 frames): `episode_observations(
   space="latent")` + `mine_pairs` over all pairs, first with an empty cache (read, encode, store), then
   again (cache hit), per encoder.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_encoders.py --threads 2
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_fork.core import MinerConfig, mine_pairs
from lerobot_fork.errors import ForkError
from lerobot_fork.latent import episode_actions, episode_observations, get_encoder, open_dataset
from lerobot_fork.latent.cache import CACHE_DIRNAME
from lerobot_fork.latent.synthetic_images import write_visual_pairs

ENCODERS = [  # (label, name, image_size)
    ("random_conv 64x64", "random_conv", None),
    ("resnet18 84x84", "resnet18", 84),
    ("resnet18 224x224", "resnet18", 224),
]


def build(name, image_size, device):
    """The encoder, and what its weights are: a pretrained file if one is at hand, else a seeded random init."""
    if name == "random_conv":
        return get_encoder(name, image_size=image_size, device=device), "seeded (no file)"
    try:
        return get_encoder(name, image_size=image_size, device=device), "pretrained file"
    except ForkError:  # no weights here: random init, the same cost
        return get_encoder(name, image_size=image_size, device=device, random_init=True), "random init"


def model_throughput(encoder, frames: int, batch: int, source: int) -> float:
    x = np.random.default_rng(0).integers(0, 256, size=(batch, 3, source, source), dtype=np.uint8)
    encoder.encode(x[:2])  # warm-up
    start = time.perf_counter()
    done = 0
    while done < frames:
        encoder.encode(x)
        done += batch
    return done / (time.perf_counter() - start)


def mine_all(root, pairs, **kw):
    obs = episode_observations(root, space="latent", progress=False, **kw)
    act = episode_actions(open_dataset(root), list(obs))
    forks = mine_pairs([(obs[p.success_episode], act[p.success_episode], obs[p.failure_episode],
                         act[p.failure_episode]) for p in pairs], MinerConfig())
    return forks


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--only", nargs="*", help="encoder labels to run (default: all)")
    parser.add_argument("--frames", type=int, default=256, help="frames per model-throughput measurement")
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--pairs", type=int, default=4, help="pairs in the end-to-end dataset")
    parser.add_argument("--steps", type=int, default=64, help="frames per episode in the end-to-end dataset")
    parser.add_argument("--source-size", type=int, default=84, help="side of the stored frames")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    workdir = Path(tempfile.mkdtemp(prefix="bench_encoders_"))
    try:
        root = workdir / "visual_pairs"
        start = time.perf_counter()
        _, pairs = write_visual_pairs(root, args.pairs, steps=args.steps, image_size=args.source_size, seed=0)
        frames = 2 * args.pairs * args.steps
        print(f"dataset: {args.pairs} pairs, {frames} frames of {args.source_size}x{args.source_size}, "
              f"written in {time.perf_counter() - start:.1f} s; torch threads {torch.get_num_threads()}, "
              f"device {args.device} (torch {torch.__version__}); load average {os.getloadavg()[0]:.1f} on "
              f"{os.cpu_count()} cores\n")
        rows = []
        for label, name, size in ENCODERS:
            if args.only and label not in args.only and name not in args.only:
                continue
            encoder, weights = build(name, size, args.device)
            fps = model_throughput(encoder, args.frames, args.batch, args.source_size)
            shutil.rmtree(root / CACHE_DIRNAME, ignore_errors=True)
            t0 = time.perf_counter()
            cold = mine_all(root, pairs, encoder=encoder, batch_size=args.batch)
            t1 = time.perf_counter()
            warm = mine_all(root, pairs, encoder=encoder, batch_size=args.batch)
            t2 = time.perf_counter()
            assert np.array_equal(cold.tau_f, warm.tau_f)
            rows.append((label, weights, fps, frames / (t1 - t0), t1 - t0, t2 - t1))
        print("| encoder | weights | model frames/s | cold frames/s (read+encode+store) | cold s | warm s (cache hit) |")
        print("|---|---|---|---|---|---|")
        for label, weights, fps, e2e, cold, warm in rows:
            print(f"| {label} | {weights} | {fps:.1f} | {e2e:.1f} | {cold:.2f} | {warm:.2f} |")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
