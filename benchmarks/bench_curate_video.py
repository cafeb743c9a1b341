"""Benchmark: `lerobot-fork curate` on a video LeRobotDataset written with lerobot's own API.

Writes (once, kept in --workdir) `--pairs` success/failure pairs with one mp4 camera through
`LeRobotDataset.create` / `add_frame` / `save_episode` / `finalize` (lerobot_fork.testing), then runs the
`lerobot-fork curate` console script on it in a subprocess and prints its wall time, peak resident memory
(getrusage of the child) and what it wrote (episodes, frames, mp4 frames kept).

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_curate_video.py               # 50 pairs = 100 episodes
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_curate_video.py --pairs 5     # quick look
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=50)
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--workdir", type=Path, default=Path("outputs/bench_curate_video"))
    args = parser.parse_args(argv)

    source = args.workdir / f"source_{args.pairs}p_{args.height}x{args.width}"
    if not (source / "meta" / "info.json").is_file():
        from lerobot_fork.testing import write_plain_lerobot_dataset

        shutil.rmtree(source, ignore_errors=True)
        t0 = time.perf_counter()
        write_plain_lerobot_dataset(source, "local/bench_video", pairs=args.pairs, seed=0, video=True,
                                    image_shape=(args.height, args.width, 3), lengths=(80, 120))
        print(f"wrote the source with lerobot's add_frame loop in {time.perf_counter() - t0:.1f} s: {source}")
    out = args.workdir / "curated"
    exe = Path(sys.executable).with_name("lerobot-fork")
    cmd = [str(exe), "curate", "--repo-id", "local/bench_video", "--root", str(source), "--output-repo-id",
           "local/bench_video_curated", "--output-root", str(out), "--overwrite"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # KiB on Linux
    if proc.returncode != 0:
        print(proc.stderr[-4000:], file=sys.stderr)
        return proc.returncode
    summary = json.loads((out / "report" / "summary.json").read_text())
    print(proc.stdout.strip())
    print(f"curate: {summary['episodes_in']} episodes ({summary['frames_in']} frames, one {args.height}x{args.width} "
          f"mp4 camera) -> {summary['episodes_out']} episodes ({summary['frames_out']} frames): wall {wall:.1f} s, "
          f"peak RSS {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
