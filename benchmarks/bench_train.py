"""Training throughput of BC-RNN-GMM: `lerobot-fork train` (lerobot-train with our plugins) against a plain torch
loop over preloaded tensors, same policy, batch, sequence length, optimizer and torch threads, in one run.

Rows (each in its own process, `--threads` torch threads, the sweep's cpu-small policy by default):
- plain loop: the dataset's frames as tensors, windows of `seq_length` frames gathered by index with the same
  padding at episode ends, `policy.forward` + Adam; timed after a warm-up;
- lerobot-fork train: `python -m lerobot_fork.cli train ...` (batched low-dim items, `lerobot_fork.datasets.
  batched_items`); steps/s is the marginal rate between a short and a long run (start-up cancels out);
- lerobot-train, lerobot's own item path: the same entry point with the batched items off.
Target (issue 14): lerobot-fork train within 1.3x of the plain loop (plain steps/s / lerobot-fork steps/s <= 1.3);
exit code 1 if not.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_train.py

The dataset is the bundled RoboMimic-layout sample converted with `lerobot-fork convert` (Can features: state 9,
environment 14, action 7), unless `--root` names a converted LeRobotDataset.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PLAIN_LOOP = r"""
import json, sys, time
import numpy as np, torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from lerobot_fork.policies.bc_rnn_gmm import BCRNNGMMConfig, BCRNNGMMPolicy

args = json.loads(sys.argv[1])
torch.manual_seed(0)
ds = LeRobotDataset(args["repo_id"], root=args["root"])
cols = ds.hf_dataset.with_format("numpy")[:]
keys = (OBS_STATE, OBS_ENV_STATE, ACTION)
data = {k: torch.from_numpy(np.ascontiguousarray(cols[k])).float() for k in keys}  # [N, D] each
ep_from = torch.as_tensor(ds.meta.episodes["dataset_from_index"])[torch.from_numpy(cols["episode_index"])]  # [N]
ep_to = torch.as_tensor(ds.meta.episodes["dataset_to_index"])[torch.from_numpy(cols["episode_index"])]
cfg = BCRNNGMMConfig(device="cpu", rnn_hidden_dim=args["hidden"], rnn_num_layers=args["layers"],
                     optimizer_lr=args["lr"],
                     input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (data[OBS_STATE].shape[1],)),
                                     OBS_ENV_STATE: PolicyFeature(FeatureType.ENV, (data[OBS_ENV_STATE].shape[1],))},
                     output_features={ACTION: PolicyFeature(FeatureType.ACTION, (data[ACTION].shape[1],))})
policy = BCRNNGMMPolicy(cfg)
optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.optimizer_lr)
deltas = torch.as_tensor(cfg.action_delta_indices)  # [T] (the observation windows are the same)
generator = torch.Generator().manual_seed(0)
n = len(data[ACTION])

def step():
    idx = torch.randint(n, (args["batch"],), generator=generator)  # [B]
    wanted = idx[:, None] + deltas[None]  # [B, T]
    start, end = ep_from[idx, None], ep_to[idx, None]
    rows = torch.minimum(torch.maximum(wanted, start), end - 1)
    pad = (wanted < start) | (wanted >= end)
    batch = {k: v[rows] for k, v in data.items()}  # [B, T, D]
    batch.update({f"{k}_is_pad": pad for k in keys})
    loss, _ = policy.forward(batch)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()

for _ in range(args["warmup"]):
    step()
t = time.perf_counter()
for _ in range(args["steps"]):
    step()
print(json.dumps({"steps_per_s": args["steps"] / (time.perf_counter() - t)}))
"""

LEROBOT_OWN_PATH = (
    "import sys; from lerobot.scripts.lerobot_train import main; from lerobot_fork.plugins import run_lerobot_entry; "
    "run_lerobot_entry('lerobot-train', main, sys.argv[1:], batched=False)"
)


def convert_sample(out: Path) -> tuple[str, Path]:
    from importlib.resources import files

    root = out / "can_sample"
    hdf5 = files("lerobot_fork.data") / "can_paired_sample.hdf5"
    subprocess.run([sys.executable, "-m", "lerobot_fork.cli", "convert", "robomimic", "--hdf5", str(hdf5),
                    "--repo-id", "local/can_sample", "--root", str(root)], check=True, capture_output=True)
    return "local/can_sample", root


def train_args(a, repo_id: str, root: Path, steps: int, out: Path) -> list[str]:
    return [f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", "--policy.type=bc_rnn_gmm",
            "--policy.device=cpu", "--policy.push_to_hub=false", f"--policy.rnn_hidden_dim={a.hidden}",
            f"--policy.rnn_num_layers={a.layers}", f"--policy.optimizer_lr={a.lr}", f"--batch_size={a.batch}",
            f"--steps={steps}", "--save_checkpoint=false", "--num_workers=0", "--wandb.enable=false", "--seed=0",
            f"--log_freq={steps}", f"--output_dir={out}"]


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"failed ({proc.returncode}): {' '.join(cmd[:6])} ...\n{proc.stderr[-3000:]}")
    return time.perf_counter() - t, proc.stdout + proc.stderr


def lerobot_rate(prefix: list[str], a, repo_id, root, tmp: Path, env, short: int, long: int) -> dict:
    """Marginal steps/s between a short and a long run of the same command, and lerobot's own logged
    update / data seconds per step of the long run."""
    times = {}
    for steps in (short, long):
        out = tmp / f"run_{len(list(tmp.iterdir()))}"
        times[steps], log = timed(prefix + train_args(a, repo_id, root, steps, out), env)
    found = re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", log)
    updt, data = (float(x) for x in found[-1]) if found else (float("nan"), float("nan"))
    per_step = (times[long] - times[short]) / (long - short)
    return {"steps_per_s": 1 / per_step, "startup_s": times[short] - short * per_step, "updt_s": updt,
            "data_s": data}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, help="a converted LeRobotDataset (default: the bundled sample, converted)")
    ap.add_argument("--repo-id", default="local/bench")
    ap.add_argument("--hidden", type=int, default=128, help="LSTM hidden units (cpu-small: 128; paper: 400)")
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1, help="torch threads of every row (cpu-small: 1)")
    ap.add_argument("--short", type=int, default=100, help="steps of the short lerobot-train run")
    ap.add_argument("--long", type=int, default=600, help="steps of the long lerobot-train run")
    ap.add_argument("--own-steps", type=int, nargs=2, default=(20, 80),
                    help="short and long steps of lerobot's own item path (~20x slower)")
    ap.add_argument("--target", type=float, default=1.3)
    a = ap.parse_args(argv)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": str(a.threads), "MKL_NUM_THREADS":
           str(a.threads)}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        repo_id, root = (a.repo_id, a.root) if a.root else convert_sample(tmp)
        runs = tmp / "runs"
        runs.mkdir()
        plain_args = json.dumps({"repo_id": repo_id, "root": str(root), "hidden": a.hidden, "layers": a.layers,
                                 "lr": a.lr, "batch": a.batch, "warmup": 20, "steps": a.long - a.short})
        _, out = timed([sys.executable, "-c", PLAIN_LOOP, plain_args], env)
        plain = json.loads(next(line for line in out.splitlines() if line.startswith('{"steps_per_s"')))
        ours = lerobot_rate([sys.executable, "-m", "lerobot_fork.cli", "train"], a, repo_id, root, runs, env,
                            a.short, a.long)
        own = lerobot_rate([sys.executable, "-c", LEROBOT_OWN_PATH], a, repo_id, root, runs, env, *a.own_steps)
    print(f"dataset {root}; LSTM {a.layers}x{a.hidden}, batch {a.batch}, seq 10, {a.threads} torch thread(s)")
    print("| path | steps/s | plain / path | start-up s | lerobot updt_s | lerobot data_s |")
    print("|---|---|---|---|---|---|")
    print(f"| plain torch loop (preloaded tensors) | {plain['steps_per_s']:.1f} | 1.00 | | | |")
    for name, row in (("lerobot-fork train (batched items)", ours), ("lerobot-train, lerobot's item path", own)):
        print(f"| {name} | {row['steps_per_s']:.1f} | {plain['steps_per_s'] / row['steps_per_s']:.2f} | "
              f"{row['startup_s']:.1f} | {row['updt_s']:.4f} | {row['data_s']:.4f} |")
    ratio = plain["steps_per_s"] / ours["steps_per_s"]
    verdict = "met" if ratio <= a.target else "NOT met"
    print(f"target: lerobot-fork train within {a.target}x of the plain loop: {ratio:.2f}x, {verdict}")
    return 0 if ratio <= a.target else 1


if __name__ == "__main__":
    raise SystemExit(main())
