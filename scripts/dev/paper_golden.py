"""Write the paper preset's forks on the bundled 12-pair sample (both alignments) as a golden file: per pair
tau_s, tau_f, keep_len, fallback and a sha256 of every signal array. tests/core/test_auto.py compares
today's miner against it; the committed file was written by the code of commit 014c0a1 (before the auto
detector), so the paper's outputs are shown unchanged since then.

    git worktree add /tmp/wt 014c0a1
    PYTHONPATH=/tmp/wt/src .venv/bin/python scripts/dev/paper_golden.py tests/core/data/paper_sample_golden.json
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path


def paper_forks() -> dict:
    from lerobot_fork.core import get_preset, mine_pairs

    sys.path.insert(0, str(Path(__file__).parent))
    from preset_golden import SIGNALS, sample_inputs  # the bundled sample as the curation reads it

    sample = sample_inputs()
    out = {}
    for align in ("time", "dtw"):
        config = get_preset("paper").replace(align=align)
        batch = mine_pairs(sample["pairs"], config, sample["pair_ids"])
        rows = []
        for k, fork in enumerate(batch):
            digest = hashlib.sha256()
            for name in SIGNALS:
                digest.update(getattr(fork, name).tobytes())
            rows.append({"pair_id": int(fork.pair_id), "tau_s": fork.tau_s, "tau_f": fork.tau_f,
                         "keep_len": fork.keep_len, "fallback": fork.fallback, "signals_sha256": digest.hexdigest()})
        out[align] = {"config_hash": config.hash(), "pairs": rows}
    return out


if __name__ == "__main__":
    Path(sys.argv[1]).write_text(json.dumps(paper_forks(), indent=1) + "\n")
