"""Byte-reproducible outputs: convert and curate (with the robomimic export) under different PYTHONHASHSEEDs
write the same bytes, stats.json included (lerobot's aggregate_stats orders its keys by a set)."""

import hashlib
import json
import os
import subprocess
import sys

from lerobot_fork.testing import write_planted_hdf5

SCRIPT = """
import sys
from lerobot_fork.cli import main
hdf5, out = sys.argv[1:3]
assert main(["convert", "robomimic", "--hdf5", hdf5, "--repo-id", "local/p", "--root", out + "/lerobot",
             "--min-length", "15"]) == 0
assert main(["curate", "--repo-id", "local/p", "--root", out + "/lerobot", "--output-repo-id", "local/c",
             "--output-root", out + "/curated", "--rule", "bc_success_equal_transitions", "--format", "robomimic",
             "--no-report"]) == 0
"""


def _digests(root):
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_outputs_are_byte_identical_across_hash_seeds(tmp_path):
    hdf5 = write_planted_hdf5(tmp_path / "planted.hdf5", 3)
    trees = {}
    for seed in ("0", "271828"):
        out = tmp_path / f"seed_{seed}"
        env = {**os.environ, "PYTHONHASHSEED": seed, "HF_HUB_OFFLINE": "1"}
        run = subprocess.run([sys.executable, "-c", SCRIPT, str(hdf5), str(out)], env=env, capture_output=True, check=False,
                             text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-3000:]
        trees[seed] = _digests(out)
        stats = json.loads((out / "lerobot" / "meta" / "stats.json").read_text())
        info = json.loads((out / "lerobot" / "meta" / "info.json").read_text())
        assert list(stats) == [k for k in info["features"] if k in stats]  # info.json's feature order
    first = trees["0"]
    assert "curated/robomimic/curated.hdf5" in first and "lerobot/meta/stats.json" in first
    for seed, tree in trees.items():
        assert tree == first, (seed, {k for k in first if tree.get(k) != first[k]})
