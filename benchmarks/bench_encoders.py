"""Encoding throughput of the frozen encoders on CPU, and the time of a first and a second `curate` run
with latent-space mining (the second reuses the latent cache), side by side in one run.

1. Model throughput: `FrozenEncoder.encode` on in-memory uint8 frames: ResNet-18 at 84x84 and 224x224
   network input and the random conv encoder. No ImageNet weights can be fetched here, so ResNet-18 is
   randomly initialised (seeded) and saved to a temporary weights file: throughput does not depend on the
   weight values.
2. `lerobot_fork.curation.curate.curate(..., space="latent")` on a generated image dataset
   (`write_visual_pairs`, 84x84 frames, with a sidecar): run 1 with an empty cache (read, encode, store,
   mine, write), run 2 reusing the cache. Their difference is the encoding; frames / difference gives the
   end-to-end read + encode throughput.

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

from lerobot_fork.curation.curate import CurateConfig
from lerobot_fork.errors import ForkError
from lerobot_fork.latent import get_encoder
from lerobot_fork.latent.cache import CACHE_DIRNAME
from lerobot_fork.latent.synthetic_images import write_visual_pairs

ENCODERS = [  # (label, encoder name for curate, architecture for the random weights file or None)
    ("random_conv 64x64", "random_conv", None),
    ("resnet18 84x84", "resnet18@84", "resnet18"),
    ("resnet18 224x224", "resnet18@224", "resnet18"),
]


def weights_for(arch, workdir):
    """A local weights file: the ImageNet one if at hand, else a seeded random init saved to `workdir`."""
    if arch is None:
        return None, "seeded (no file)"
    try:
        return get_encoder(arch).spec.weights_file, "ImageNet file"
    except ForkError:
        path = Path(workdir) / f"{arch}-random.pth"
        if not path.exists():
            torch.save(get_encoder(arch, random_init=True).module.state_dict(), path)
        return str(path), "random init"


def model_throughput(encoder, frames: int, batch: int, source: int, repeats: int) -> float:
    """Best of `repeats` runs of `frames` frames (the best run is the least disturbed by other load)."""
    x = np.random.default_rng(0).integers(0, 256, size=(batch, 3, source, source), dtype=np.uint8)
    encoder.encode(x[:2])  # warm-up
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        done = 0
        while done < frames:
            encoder.encode(x)
            done += batch
        best = max(best, done / (time.perf_counter() - start))
    return best


def write_pair_sidecar(root, pairs):
    """The sidecar `curate` reads: each pair's success and failure, with the planted fork."""
    from lerobot_fork.datasets.sidecar import SIDECAR_FORMAT, write_sidecar

    episodes = []
    for k, p in enumerate(pairs):
        for ep, success in ((p.success_episode, True), (p.failure_episode, False)):
            episodes.append({
                "episode_index": ep, "source_demo": f"demo_{ep}", "success": success, "return": float(success),
                "masks": [], "init_state": [float(k)], "model_file": "", "pair_id": k,
                "role": "success" if success else "failure", "true_fork": None if success else p.fork,
                "failure_mode": None if success else "toss",
            })
    episodes.sort(key=lambda e: e["episode_index"])
    source = {"file": "generated", "sha256": "", "env_args": {}, "adapter": "lerobot_fork.latent.synthetic_images"}
    write_sidecar(root, {"format": SIDECAR_FORMAT, "source": source, "episodes": episodes})


def timed_curate(root, out, config):
    from lerobot_fork.curation.curate import curate

    start = time.perf_counter()
    result = curate("local/visual_pairs", root, "local/curated", out, config, overwrite=True, report=False,
                    progress=False)
    return time.perf_counter() - start, result


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--only", nargs="*", help="encoder labels to run (default: all)")
    parser.add_argument("--frames", type=int, default=128, help="frames per model-throughput run")
    parser.add_argument("--repeats", type=int, default=3, help="model-throughput runs (the best is shown)")
    parser.add_argument("--batch", type=int, default=64, help="frames per batch of the model-throughput runs")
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
        write_pair_sidecar(root, pairs)
        rows = []
        for label, name, arch in ENCODERS:
            if args.only and label not in args.only and name not in args.only:
                continue
            weights, kind = weights_for(arch, workdir)
            encoder = get_encoder(name, weights=weights, device=args.device)
            fps = model_throughput(encoder, args.frames, args.batch, args.source_size, args.repeats)
            config = CurateConfig(space="latent", encoder=name, encoder_weights=weights, device=args.device)
            shutil.rmtree(root / CACHE_DIRNAME, ignore_errors=True)
            cold, first = timed_curate(root, workdir / "out1", config)
            warm, second = timed_curate(root, workdir / "out2", config)
            assert first.table.equals(second.table)  # same forks and cuts from the cached latents
            rows.append((label, kind, fps, frames / max(cold - warm, 1e-9), cold, warm))
        print("| encoder | weights | model frames/s (best of runs) | read+encode frames/s (run 1 - run 2) | curate run 1 s "
              "(empty cache) | curate run 2 s (cache hit) |")
        print("|---|---|---|---|---|---|")
        for label, kind, fps, e2e, cold, warm in rows:
            print(f"| {label} | {kind} | {fps:.1f} | {e2e:.1f} | {cold:.2f} | {warm:.2f} |")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
