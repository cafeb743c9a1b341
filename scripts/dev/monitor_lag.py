"""Development look at a stall signal for the runtime monitor (issue 15; development split only): how far the
attempt lags the references it follows. lag(t) = t - j*(t), the median over the followed references of the
elapsed steps minus the aligned frame (`core.monitor.episode_scores`' "aligned"); a stall (the attempt hovering
where the references pass) makes it grow. Prints the AUROC of the episode maximum of lag, of the monitor's S and
of episode length on the test rollouts, and lag's spread on successes and failures.

    HF_HUB_OFFLINE=1 python scripts/dev/monitor_lag.py outputs/monitor_eval_s0_dev_early --split-seed 0
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd


def scored_rollouts(folder: Path, split_seed: int) -> tuple:
    """(library, one dict per recorded rollout of the split: "calibration" (bool), "success", and the monitor's
    `episode_scores` of it under "scores")."""
    from lerobot_fork.core.monitor import episode_scores
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.experiments.monitor_eval import _episodes, episode_inputs
    from lerobot_fork.monitor.library_io import load_library, observation_keys

    first, count = json.loads((folder / "config.json").read_text())["calibration_seeds"]
    lib_dir = folder / "libraries" / f"s{split_seed}"
    lib, keys = load_library(lib_dir), observation_keys(lib_dir, RobosuiteCanEnvConfig().features_map)
    out = []
    for path in sorted((folder / "rollouts").glob(f"*_s{split_seed}_*.npz")):
        for seed, ep in sorted(_episodes(path).items()):
            out.append({"policy": path.stem, "calibration": first <= seed < first + count,
                        "success": bool(ep["success"]), "scores": episode_scores(lib, *episode_inputs(ep, keys))})
    return lib, out


def main(argv=None) -> int:
    from lerobot_fork.evaluation.failure_prediction import roc_curve

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="a monitor_eval output folder (with rollouts/ and libraries/)")
    ap.add_argument("--split-seed", type=int, default=0)
    a = ap.parse_args(argv)
    rows = []
    for r in scored_rollouts(a.folder, a.split_seed)[1]:
        al = r["scores"]["aligned"]
        lag = np.median(np.arange(len(al))[:, None] - al, axis=1)
        rows.append({"policy": r["policy"], "test": not r["calibration"], "success": r["success"],
                     "steps": len(al), "lag_max": lag.max(), "S_max": r["scores"]["score"].max()})
    test = pd.DataFrame(rows).query("test")
    for col in ("lag_max", "S_max", "steps"):
        fpr, tpr = roc_curve(test[~test.success][col].to_numpy(), test[test.success][col].to_numpy())
        print(f"{col}: AUROC {np.trapezoid(tpr, fpr):.3f}")
    print(test.groupby("success")[["lag_max", "steps"]].describe().T.round(1).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
