"""Write the paper preset's forks on the bundled 12-pair sample (both alignments) as a golden file: per pair
tau_s, tau_f, keep_len, fallback and a sha256 of every signal array. tests/core/test_paper_golden.py compares
today's miner against it; the committed file was written by the code of commit 014c0a1 (before the auto
detector), so the paper's outputs are shown unchanged since then.

    git worktree add /tmp/wt 014c0a1
    PYTHONPATH=/tmp/wt/src .venv/bin/python scripts/dev/paper_golden.py tests/core/data/paper_sample_golden.json
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path


def paper_forks() -> dict:
    from lerobot_fork.core import get_preset, mine_pairs
    from lerobot_fork.curation.observations import mining_arrays
    from lerobot_fork.curation.pairs import pair_episodes
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic
    from lerobot_fork.datasets.sidecar import read_sidecar
    from lerobot_fork.latent.observation_space import open_dataset

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sample"
        convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
        ds, sidecar = open_dataset(root, "local/can_sample"), read_sidecar(root)
        pairs = pair_episodes(sidecar["episodes"]).pairs
        obs, act = mining_arrays(ds, sidecar, progress=False)
    out = {}
    for align in ("time", "dtw"):
        config = get_preset("paper").replace(align=align)
        batch = mine_pairs([(obs[s], act[s], obs[f], act[f]) for _, s, f, _ in pairs], config,
                           [int(p) for p, *_ in pairs])
        rows = []
        for k, fork in enumerate(batch):
            digest = hashlib.sha256()
            for name in ("jmap", "d_o", "d_a", "d_plus", "score_raw", "score", "candidates"):
                digest.update(getattr(fork, name).tobytes())
            rows.append({"pair_id": int(fork.pair_id), "tau_s": fork.tau_s, "tau_f": fork.tau_f,
                         "keep_len": fork.keep_len, "fallback": fork.fallback, "signals_sha256": digest.hexdigest()})
        out[align] = {"config_hash": config.hash(), "pairs": rows}
    return out


if __name__ == "__main__":
    Path(sys.argv[1]).write_text(json.dumps(paper_forks(), indent=1) + "\n")
