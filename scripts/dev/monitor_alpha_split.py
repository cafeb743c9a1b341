"""Development look at how the monitor's union splits alpha between its two terms (issue 15; development folders
only): S at share * alpha and the stall term d at (1 - share) * alpha, both conformal on the successful calibration
rollouts (a union bound for every share; the monitor uses 0.5). Reads a monitor_eval results folder's records
(fork-monitor and fork-stall traces) and prints the test metrics per share.

    python scripts/dev/monitor_alpha_split.py recipes/monitor_eval/results/2026-12-22_split0_dev_early_stall
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from lerobot_fork.errors import ForkError
    from lerobot_fork.evaluation.failure_prediction import calibrated_threshold, detector_metrics
    from lerobot_fork.experiments.monitor_eval import STALL, load_records

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--shares", type=float, nargs="+", default=[0.2, 0.35, 0.5, 0.65, 0.8])
    a = ap.parse_args(argv)
    episodes, traces, record = load_records(a.folder)
    alpha = record["config"]["alpha"]
    for seed, eps in episodes.groupby("split_seed"):
        cal = eps[(eps.set == "calibration") & eps.success].episode
        test = eps[eps.set == "test"]
        failed = ~test.success.to_numpy()
        for share in a.shares:
            try:
                t_s = calibrated_threshold([traces[f"{e}/fork-monitor"] for e in cal], share * alpha)
                t_d = calibrated_threshold([traces[f"{e}/{STALL}"] for e in cal], (1 - share) * alpha)
            except ForkError as err:  # the smaller level needs more calibration successes
                print(f"split {seed}, S share {share:.2f}: {err}")
                continue
            union = [np.maximum(traces[f"{e}/fork-monitor"] / max(t_s, 1e-12), traces[f"{e}/{STALL}"] / max(t_d, 1e-12))
                     for e in test.episode]
            m = detector_metrics(union, failed, 1.0)
            print(f"split {seed}, S share {share:.2f}: BA {m['balanced_accuracy']:.3f} (TPR {m['tpr']:.3f}, TNR "
                  f"{m['tnr']:.3f}), detection {m['detection_fraction_mean']:.3f} (tau_S {t_s:.1f}, tau_d {t_d:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
