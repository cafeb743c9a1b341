"""Low-dimensional reproduction of CoP-Miner's closed-loop result (paper Tables I-III, Fig. 1-2).

    # data: 100 generated paired Can demonstrations (failures toss the can, like the real Can Paired)
    lerobot-fork generate can-paired --pairs 100 --seed 1 --failure-modes toss --out outputs/can_paired_100_toss.hdf5
    lerobot-fork convert robomimic --hdf5 outputs/can_paired_100_toss.hdf5 --repo-id local/can100 --root outputs/can100
    # sweep (resumable: rerun the same command after a kill)
    python recipes/lowdim_can/sweep.py --preset cpu-small --root outputs/can100 --out outputs/sweep_cpu_small

Presets:
  paper      the paper's budget (LSTM 2x400, lr 1e-4, 300 epochs x 100 steps, 50 rollouts, 11 split seeds,
             20/50/80 train pairs); for a GPU (--device cuda).
  cpu-small  5 methods x 3 split seeds at 80 train pairs on 2 CPU cores: LSTM 2x128, lr 1e-3, batch 100,
             9,000 steps, 50 rollouts; two runs at a time, one torch thread and one rollout process each;
             BC-success also gets a learning curve (3 checkpoints, 20 rollouts each) on split seed 0.
             9,000 steps: the 15,000-step BC-success learning curve measured here read 0/20 at 3,000,
             18/20 at 6,000, 20/20 at 9,000, 18/20 at 12,000, 48/50 at 15,000 steps.
  cpu-data-efficiency
             issue 14's sweep on the operator family (mixed failure modes): BC-all, BC-success, CoP-prefix (the
             default detector, auto), CoP-prefix-paper (the paper's rule, time alignment), Midpoint-prefix,
             CoP+16 (the auto fork + 16 frames) x 5 split seeds x 20 / 50 train pairs = 60 runs, cpu-small's
             policy and trainer, 50 rollouts, no learning curves. Data:
               lerobot-fork generate can-paired --family operator --pairs 100 --seed 23 \
                   --failure-modes toss,knock,dropback,hesitate --out outputs/gen/operator_mixed_s23.hdf5
               lerobot-fork convert robomimic --hdf5 outputs/gen/operator_mixed_s23.hdf5 --repo-id local/op23 \
                   --root outputs/ds/operator_mixed_s23
             or, on another machine (where those commands give a file that differs in the last digits), the
             copy the sweep read since 2026-12-18: tar -xJf recipes/lowdim_can/data/operator_mixed_s23.tar.xz \
                   -C outputs/ds   (recipes/lowdim_can/data/README.md)
  smoke      a few steps and two rollouts, to check the plumbing (tests run it).
"""

from __future__ import annotations

import argparse

from lerobot_fork.experiments.lowdim_sweep import METHOD_RULES, SweepConfig, run_sweep

PRESETS = {
    "paper": dict(methods=("BC-all", "BC-success", "CoP-prefix", "Midpoint-prefix", "Shuffled-prefix",
                           "Global-median-prefix", "BC-success-equal-transitions", "CoP+16"),
                  split_seeds=tuple(range(11)), train_pairs=(20, 50, 80), rnn_hidden_dim=400, lr=1e-4,
                  steps=30_000, rollouts=50, curve_points=10),
    "cpu-small": dict(methods=("BC-all", "BC-success", "CoP-prefix", "Midpoint-prefix", "Shuffled-prefix"),
                      split_seeds=(0, 1, 2), train_pairs=(80,), rnn_hidden_dim=128, lr=1e-3, steps=9_000,
                      rollouts=50, curve_points=3, curve_rollouts=20, parallel_runs=2, threads=1, workers=1),
    "cpu-data-efficiency": dict(methods=("BC-all", "BC-success", "CoP-prefix", "CoP-prefix-paper",
                                         "Midpoint-prefix", "CoP+16"),
                                split_seeds=(0, 1, 2, 3, 4), train_pairs=(20, 50), preset="auto", align=None,
                                rnn_hidden_dim=128, lr=1e-3, steps=9_000, rollouts=50, curve_points=0,
                                parallel_runs=2, threads=1, workers=1),
    "smoke": dict(methods=("BC-success", "CoP-prefix"), split_seeds=(0,), rnn_hidden_dim=16, lr=1e-3, steps=4,
                  batch_size=8, rollouts=2, horizon=30, workers=1, curve_points=2, curve_rollouts=1),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=sorted(PRESETS), default="cpu-small")
    ap.add_argument("--repo-id", default="local/can100")
    ap.add_argument("--root", required=True, help="paired LeRobotDataset (from lerobot-fork convert robomimic)")
    ap.add_argument("--out", required=True, help="sweep folder (resumes if it exists)")
    ap.add_argument("--methods", nargs="+", choices=list(METHOD_RULES), help="override the preset's methods")
    ap.add_argument("--train-pairs", nargs="+", type=int)
    ap.add_argument("--split-seeds", nargs="+", type=int)
    ap.add_argument("--steps", type=int, help="override the preset's training steps")
    ap.add_argument("--curve-points", type=int, help="override the preset's learning-curve checkpoints")
    ap.add_argument("--curve-methods", nargs="+", choices=list(METHOD_RULES),
                    help="methods with a learning curve (on the first split seed; default: the preset's)")
    ap.add_argument("--keep-checkpoints", action="store_true",
                    help="keep the learning curve's checkpoints (early-checkpoint policies for the monitor)")
    ap.add_argument("--fork-preset", help="fork-miner preset of the CoP-derived methods (default: the preset's)")
    ap.add_argument("--align", choices=["time", "dtw"], help="alignment of that preset (default: time)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--workers", type=int, help="rollout worker processes per run")
    ap.add_argument("--parallel-runs", type=int, help="runs at once")
    args = ap.parse_args(argv)
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in
                 (("methods", args.methods), ("train_pairs", args.train_pairs), ("split_seeds", args.split_seeds),
                  ("steps", args.steps), ("curve_points", args.curve_points),
                  ("curve_methods", args.curve_methods), ("keep_checkpoints", args.keep_checkpoints or None),
                  ("workers", args.workers), ("parallel_runs", args.parallel_runs), ("preset", args.fork_preset),
                  ("align", args.align)) if v is not None}
    cfg = SweepConfig(repo_id=args.repo_id, root=args.root, out=args.out, device=args.device,
                      **{**PRESETS[args.preset], **overrides}, notes={"preset": args.preset})
    runs = run_sweep(cfg)
    print(f"{len(runs)} runs finished; tables and figures in {cfg.out}")
    print(open(f"{cfg.out}/results.md").read())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
