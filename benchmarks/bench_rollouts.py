"""Rollout throughput on robosuite Can: N seeded episodes serially, then over W worker processes.

Both runs use worker processes with one torch thread each (1 worker = serial), timed after start-up.
Prints env steps per second for both, the parallel/serial ratio (with and without the workers' start-up),
and checks that both gave identical per-seed results (success, steps, final simulator state digest).
Exit code 1 if they differ.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_rollouts.py --episodes 8 --horizon 200 --workers 2

The default policy is an untrained bc_rnn_gmm at robomimic's size (LSTM 2 x 400, 5 modes): it never
succeeds, so every episode runs the full horizon. `--policy DIR` rolls out a saved policy instead.
"""

from __future__ import annotations

import argparse
import sys
import time


def untrained_policy(hidden: int):
    import torch
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

    from lerobot_fork.policies.bc_rnn_gmm import BCRNNGMMConfig, BCRNNGMMPolicy

    torch.manual_seed(0)
    return BCRNNGMMPolicy(
        BCRNNGMMConfig(
            device="cpu",
            rnn_hidden_dim=hidden,
            input_features={
                OBS_STATE: PolicyFeature(FeatureType.STATE, (9,)),
                OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (14,)),
            },
            output_features={ACTION: PolicyFeature(FeatureType.ACTION, (7,))},
        )
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8, help="number of seeded episodes (seeds 0..N-1)")
    parser.add_argument("--horizon", type=int, default=200, help="steps per episode (robomimic: 400)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes for the parallel run")
    parser.add_argument(
        "--policy", default=None, help="a saved policy directory (default: untrained bc_rnn_gmm)"
    )
    parser.add_argument("--hidden", type=int, default=400, help="LSTM width of the untrained default policy")
    args = parser.parse_args(argv)

    from lerobot_fork.envs import RobosuiteCanEnvConfig
    from lerobot_fork.rollout import RolloutPool, success_rate

    policy = args.policy or untrained_policy(args.hidden)
    env_cfg = RobosuiteCanEnvConfig(episode_length=args.horizon)
    seeds = list(range(args.episodes))

    def timed(n_workers: int):
        """(results, start-up seconds, rollout seconds) on a pool of n_workers processes."""
        t0 = time.perf_counter()
        with RolloutPool(policy, env_cfg, n_workers=n_workers) as pool:
            pool.warm_up()
            t1 = time.perf_counter()
            results = pool.run(seeds)
            return results, t1 - t0, time.perf_counter() - t1

    serial, start_1, t_serial = timed(1)
    parallel, start_w, t_parallel = timed(args.workers)
    steps = sum(r.steps for r in serial)
    print(f"episodes {args.episodes}, horizon {args.horizon}, env steps {steps}, workers {args.workers}")
    print(
        f"serial    {t_serial:7.1f} s {steps / t_serial:7.1f} steps/s (1 worker; {start_1:.1f} s start-up)"
    )
    print(
        f"parallel  {t_parallel:7.1f} s  {steps / t_parallel:7.1f} steps/s  "
        f"({args.workers} workers, after {start_w:.1f} s start-up)"
    )
    print(
        f"ratio parallel/serial: {t_serial / t_parallel:.2f} (rollouts only), "
        f"{(t_serial + start_1) / (t_parallel + start_w):.2f} (with start-up)"
    )
    print(f"success rate: serial {success_rate(serial):.2f}, parallel {success_rate(parallel):.2f}")
    if serial != parallel:
        for a, b in zip(serial, parallel, strict=True):
            if a != b:
                print(f"MISMATCH seed {a.seed}: serial {a} parallel {b}")
        return 1
    print("per-seed results identical: yes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
