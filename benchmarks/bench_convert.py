"""Benchmark: RoboMimic HDF5 -> LeRobotDataset with lerobot's plain add_frame loop vs the lerobot-fork adapter.

Synthesises a low-dim file in the RoboMimic layout (default 200 demos of ~100 steps, random arrays), converts
it both ways in one run, checks that both outputs hold the same frames (data parquet tables equal, same
meta/info.json and meta/stats.json, compared as JSON), and prints the times and the ratio.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_convert.py            # target: ratio >= 10
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_convert.py --demos 20 # quick look

Both paths read the file with the same `RobomimicReader`; the baseline then calls `LeRobotDataset.add_frame`
for every frame, `save_episode` per demo and `finalize` (lerobot_fork.datasets.lerobot_writer.write_with_add_frame).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--demos", type=int, default=200, help="number of demos (even: success/failure pairs)"
    )
    parser.add_argument("--min-steps", type=int, default=80, help="shortest demo")
    parser.add_argument("--max-steps", type=int, default=120, help="longest demo")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--workdir", type=Path, default=None, help="where to write (default: a temporary folder)"
    )
    args = parser.parse_args(argv)

    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)  # torchcodec/FFmpeg noise
    import datasets
    import pyarrow.parquet as pq

    from lerobot_fork.datasets.adapter_spec import load_adapter_spec
    from lerobot_fork.datasets.lerobot_writer import write_with_add_frame
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic
    from lerobot_fork.datasets.robomimic_reader import RobomimicReader
    from lerobot_fork.datasets.synthetic_robomimic import build_demos, write_robomimic

    datasets.disable_progress_bars()  # lerobot's embed_images prints one "Map" bar per episode
    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        work = Path(tmp)
        demos = build_demos(
            args.demos // 2, seed=args.seed, length_range=(args.min_steps, args.max_steps + 1)
        )
        source = write_robomimic(work / "bench.hdf5", demos)
        frames = sum(len(d["actions"]) for d in demos.values())
        print(f"source: {len(demos)} demos, {frames} frames, {source.stat().st_size / 2**20:.1f} MiB")

        spec = load_adapter_spec("robomimic_can_paired")
        start = time.perf_counter()
        with RobomimicReader(source, spec) as reader:
            episodes = ({**e.frames, "task": spec.task} for e in reader)
            baseline = write_with_add_frame(
                work / "add_frame",
                "local/bench",
                spec.fps,
                reader.features,
                episodes,
                robot_type=spec.robot_type,
            )
        baseline_s = time.perf_counter() - start

        start = time.perf_counter()
        adapter = convert_robomimic(source, "local/bench", work / "adapter")
        adapter_s = time.perf_counter() - start

        same = True
        for name in sorted(p.relative_to(baseline) for p in baseline.rglob("*") if p.is_file()):
            if name.suffix == ".parquet":
                equal = pq.read_table(baseline / name).equals(pq.read_table(adapter / name))
            elif name.suffix == ".json":  # same content; the adapter writes stats.json keys in a fixed order
                equal = json.loads((baseline / name).read_text()) == json.loads((adapter / name).read_text())
            else:
                equal = (baseline / name).read_bytes() == (adapter / name).read_bytes()
            if not equal:
                print(f"DIFFERENT: {name}")
                same = False
        if not same:
            return 1
        print("outputs hold the same frames (data and meta files equal)")
        print(f"add_frame loop: {baseline_s:7.2f} s  ({frames / baseline_s:8.0f} frames/s)")
        print(f"adapter:        {adapter_s:7.2f} s  ({frames / adapter_s:8.0f} frames/s)")
        print(f"ratio:          {baseline_s / adapter_s:7.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
