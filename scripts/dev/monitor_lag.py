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


def main(argv=None) -> int:
    from lerobot_fork.core.monitor import episode_scores
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.evaluation.failure_prediction import roc_curve
    from lerobot_fork.experiments.monitor_eval import _episodes, episode_inputs
    from lerobot_fork.monitor.library_io import load_library, observation_keys

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="a monitor_eval output folder (with rollouts/ and libraries/)")
    ap.add_argument("--split-seed", type=int, default=0)
    a = ap.parse_args(argv)
    cfg = json.loads((a.folder / "config.json").read_text())
    first, count = cfg["calibration_seeds"]
    lib_dir = a.folder / "libraries" / f"s{a.split_seed}"
    lib, keys = load_library(lib_dir), observation_keys(lib_dir, RobosuiteCanEnvConfig().features_map)
    rows = []
    for path in sorted((a.folder / "rollouts").glob(f"*_s{a.split_seed}_*.npz")):
        for seed, ep in sorted(_episodes(path).items()):
            x, act = episode_inputs(ep, keys)
            r = episode_scores(lib, x, act)
            lag = np.median(np.arange(len(x))[:, None] - r["aligned"], axis=1)
            rows.append({"policy": path.stem, "test": not first <= seed < first + count,
                         "success": bool(ep["success"]), "steps": len(x), "lag_max": lag.max(),
                         "S_max": r["score"].max()})
    test = pd.DataFrame(rows).query("test")
    for col in ("lag_max", "S_max", "steps"):
        fpr, tpr = roc_curve(test[~test.success][col].to_numpy(), test[test.success][col].to_numpy())
        print(f"{col}: AUROC {np.trapezoid(tpr, fpr):.3f}")
    print(test.groupby("success")[["lag_max", "steps"]].describe().T.round(1).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
