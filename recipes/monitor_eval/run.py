"""Issue 15's evaluation protocol: roll the closed-loop sweep's policies out from the same seeded initial states,
score every step with the fork monitor and the baselines, and write the records (see
`lerobot_fork.experiments.monitor_eval`). Resumable: each policy's rollouts are kept as they finish.

    HF_HUB_OFFLINE=1 python recipes/monitor_eval/run.py --sweep outputs/sweep_data_eff_m2 \\
        --repo-id local/op23 --root outputs/ds/operator_mixed_s23 --out outputs/monitor_eval
    python recipes/monitor_eval/report.py outputs/monitor_eval
"""

from __future__ import annotations

import argparse

from lerobot_fork.experiments.monitor_eval import MonitorEvalConfig, run_eval


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweep", required=True, help="closed-loop sweep folder whose runs hold their checkpoints")
    ap.add_argument("--repo-id", required=True)
    ap.add_argument("--root", required=True, help="the sweep's source dataset")
    ap.add_argument("--out", required=True)
    ap.add_argument("--train-pairs", type=int, default=50)
    ap.add_argument("--split-seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--methods", nargs="+", default=["BC-all", "CoP+16", "CoP-prefix", "BC-success"])
    ap.add_argument("--test-seeds", type=int, nargs=2, default=[200_000, 50], metavar=("FIRST", "COUNT"))
    ap.add_argument("--calibration-seeds", type=int, nargs=2, default=[300_000, 25], metavar=("FIRST", "COUNT"))
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--step-cap", type=float, default=2.0, help="the fork monitor's cap on a step's divergence")
    ap.add_argument("--phase-bins", type=int, default=20,
                    help="the fork monitor's stall term: phase bins (0: none, the monitor before session 23)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--horizon", type=int, default=400)
    ap.add_argument("--test-perturbation", type=float, default=0.0,
                    help="std (rad) of the seeded arm-joint perturbation of the test starts (0: none)")
    ap.add_argument("--calibration-perturbation", type=float, default=0.0,
                    help="the same for the calibration starts (0: none)")
    a = ap.parse_args(argv)
    cfg = MonitorEvalConfig(sweep=a.sweep, repo_id=a.repo_id, root=a.root, out=a.out, train_pairs=a.train_pairs,
                            split_seeds=tuple(a.split_seeds), methods=tuple(a.methods),
                            test_seeds=tuple(a.test_seeds), calibration_seeds=tuple(a.calibration_seeds),
                            alpha=a.alpha, step_cap=a.step_cap, phase_bins=a.phase_bins, workers=a.workers,
                            horizon=a.horizon,
                            test_perturbation=a.test_perturbation,
                            calibration_perturbation=a.calibration_perturbation)
    out = run_eval(cfg)
    print(f"records in {out}; tables and plots: python recipes/monitor_eval/report.py {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
