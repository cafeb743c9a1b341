"""A tiny train and one rollout through `lerobot-fork train` / `eval` and through plain `lerobot-train` /
`lerobot-eval` with `--*.discover_packages_path`, each in a subprocess (slow: imports, simulation)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

TINY_POLICY = [
    "--policy.type=bc_rnn_gmm",
    "--policy.device=cpu",
    "--policy.push_to_hub=false",
    "--policy.rnn_hidden_dim=8",
    "--policy.num_modes=2",
]
TRAIN = ["--batch_size=4", "--steps=2", "--num_workers=0", "--wandb.enable=false", "--log_freq=1", "--seed=0"]
EVAL = [
    "--env.type=robosuite_can",
    "--env.episode_length=12",
    "--eval.n_episodes=1",
    "--eval.batch_size=1",
    "--policy.device=cpu",
    "--seed=7",
]


def console(name: str, module: str) -> list[str]:
    script = Path(sys.executable).with_name(name)
    return [str(script)] if script.exists() else [sys.executable, "-m", module]


def run(cmd: list[str]) -> str:
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "OMP_NUM_THREADS": "1",
    }
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, (
        f"{cmd}\n--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-6000:]}"
    )
    return proc.stdout + proc.stderr


def check_checkpoint(out: Path, log: str) -> Path:
    model = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((model / "config.json").read_text())["type"] == "bc_rnn_gmm"
    assert (model / "model.safetensors").is_file() and (model / "policy_preprocessor.json").is_file()
    state = json.loads((out / "checkpoints" / "last" / "training_state" / "training_step.json").read_text())
    assert state["step"] == 2
    assert "step:2" in log and "log_likelihood" in log
    return model


def check_eval(out: Path) -> None:
    info = json.loads((out / "eval_info.json").read_text())
    metrics = info["per_task"][0]["metrics"]
    assert info["per_task"][0]["task_group"] == "robosuite_can"
    assert len(metrics["successes"]) == 1 and metrics["successes"] == [False]  # 12 steps cannot succeed
    assert info["overall"]["n_episodes"] == 1


def test_lerobot_fork_train_then_eval(make_dataset, tmp_path):
    root = make_dataset()
    log = run(
        [
            sys.executable,
            "-m",
            "lerobot_fork.cli",
            "train",
            "--dataset.repo_id=local/ds",
            f"--dataset.root={root}",
            *TINY_POLICY,
            *TRAIN,
            f"--output_dir={tmp_path / 'train'}",
        ]
    )
    model = check_checkpoint(tmp_path / "train", log)
    run(
        [
            sys.executable,
            "-m",
            "lerobot_fork.cli",
            "eval",
            f"--policy.path={model}",
            f"--env.env_args_path={root}",
            *EVAL,
            f"--output_dir={tmp_path / 'eval'}",
        ]
    )
    check_eval(tmp_path / "eval")


def test_plain_lerobot_train_then_eval_with_discover_packages_path(make_dataset, tmp_path):
    root = make_dataset()
    log = run(
        [
            *console("lerobot-train", "lerobot.scripts.lerobot_train"),
            "--policy.discover_packages_path=lerobot_fork.policies",
            "--dataset.repo_id=local/ds",
            f"--dataset.root={root}",
            *TINY_POLICY,
            *TRAIN,
            f"--output_dir={tmp_path / 'train'}",
        ]
    )
    model = check_checkpoint(tmp_path / "train", log)
    run(
        [
            *console("lerobot-eval", "lerobot.scripts.lerobot_eval"),
            "--policy.discover_packages_path=lerobot_fork.policies",
            "--env.discover_packages_path=lerobot_fork.envs",
            f"--policy.path={model}",
            *EVAL,
            f"--output_dir={tmp_path / 'eval'}",
        ]
    )
    check_eval(tmp_path / "eval")


def test_lerobot_fork_train_help_is_lerobot_trains_help():
    out = run([sys.executable, "-m", "lerobot_fork.cli", "train", "--help"])
    assert "--policy.type" in out and "--dataset.repo_id" in out


def test_monitor_stop_on_alarm_ends_an_episode_inside_lerobot_eval(make_dataset, tmp_path):
    """A library of still attempts far from anything the robot does alarms at the first step: with
    --monitor.stop_on_alarm=true lerobot-eval's episode ends there, unsuccessful, and the trace says stopped."""
    import numpy as np

    from lerobot_fork.core.monitor import build_library, calibrate_threshold
    from lerobot_fork.monitor.library_io import save_library

    root = make_dataset()
    log = run([sys.executable, "-m", "lerobot_fork.cli", "train", "--dataset.repo_id=local/ds",
               f"--dataset.root={root}", *TINY_POLICY, *TRAIN, f"--output_dir={tmp_path / 'train'}"])
    model = check_checkpoint(tmp_path / "train", log)
    rng = np.random.default_rng(0)
    still = [(5.0 + 0.01 * rng.normal(size=(30, 23)), 0.01 * rng.normal(size=(30, 7))) for _ in range(40)]
    library = calibrate_threshold(build_library(still[:20], [True] * 20, range(6), (6,)), still[20:], alpha=0.1)
    save_library(library, tmp_path / "lib", {"state_keys": ["observation.state", "observation.environment_state"]})
    run([sys.executable, "-m", "lerobot_fork.cli", "eval", f"--policy.path={model}", f"--env.env_args_path={root}",
         *EVAL, f"--output_dir={tmp_path / 'eval'}", f"--monitor.library={tmp_path / 'lib'}",
         "--monitor.stop_on_alarm=true"])
    check_eval(tmp_path / "eval")
    traces = [json.loads(p.read_text()) for p in sorted((tmp_path / "eval" / "monitor").glob("episode_*.json"))]
    assert len(traces) == 1 and traces[0]["stopped"] and traces[0]["alarm_step"] == 0 and traces[0]["steps"] == 1
