"""What failed closed-loop Can rollouts did with the can, read from the observations they recorded.

Observations are the robosuite Can env's (`envs.robosuite_can_env`): `environment_state` is robomimic's "object"
in robosuite 1.5 order (can-to-eef position 3, can-to-eef quaternion 4, can position 3, can quaternion 4). The
kinds, decided in this order on the whole episode:

    left the workspace   the can went below the bins (off the table: tossed or knocked off)
    pushed               never lifted, but moved on the table by more than PUSH (knocked or shoved)
    not reached          never lifted and the gripper never came within REACH of the can
    reached, not lifted  the gripper came close, the can stayed put (missed or abandoned grasp, hesitation)
    dropped              lifted, back down by the end (fell back, or let go outside the target)
    set down off target  lifted, let go, and resting above its start height (on a bin wall or divider)
    held at the horizon  lifted, still up and still in the gripper when the episode ran out

`COARSE` maps them onto `monitor_eval`'s four kinds (the first three are its "never lifted", the last two its
"held at the horizon"). Thresholds are the Can task's geometry (a 4 cm lift is the scripted generator's own lift
test), for this analysis only, not defaults of any detector. Kinds are computed from an episode's measures
(`can_measures`), which the records keep, so `read_records` sorts recorded episodes by the rule as it is now.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from lerobot_fork.sim.expert import CAN_GONE_Z

CAN_TO_EEF = slice(0, 3)
CAN_POS = slice(7, 10)
CAN_Z = 9
LIFT = 0.04  # m above its initial height: the can is off the table
PUSH = 0.03  # m the can's centre moved on the table (it is 6.6 cm wide): pushed, not resting
REACH = 0.03  # m between the can's centre and the gripper's: within grasping distance
HOLD = 0.06  # m: a can whose centre is farther from the gripper than this is not in its fingers

KINDS = ("left the workspace", "pushed", "not reached", "reached, not lifted", "dropped", "set down off target",
         "held at the horizon")
COARSE = {"left the workspace": "left the workspace", "pushed": "never lifted", "not reached": "never lifted",
          "reached, not lifted": "never lifted", "dropped": "dropped", "set down off target": "held at the horizon",
          "held at the horizon": "held at the horizon"}


def can_measures(env_state: np.ndarray) -> dict[str, float]:
    """Summary of one episode's can from its environment_state [T, 14]: highest lift above the start, largest
    horizontal move from the start, closest gripper approach, lowest height, final lift and final gripper
    distance (all in metres)."""
    x = np.asarray(env_state, np.float64)
    can = x[:, CAN_POS]
    lift = can[:, 2] - can[0, 2]
    reach = np.linalg.norm(x[:, CAN_TO_EEF], axis=1)
    return {"max_lift": float(lift.max()), "final_lift": float(lift[-1]),
            "max_push": float(np.linalg.norm(can[:, :2] - can[0, :2], axis=1).max()),
            "min_reach": float(reach.min()), "min_z": float(can[:, 2].min()), "final_reach": float(reach[-1])}


def failure_kind(env_state: np.ndarray, success: bool) -> str | None:
    """The kind (see the module doc) of a failed episode; None for a success."""
    return kind_of(can_measures(env_state), success)


def kind_of(m: dict, success: bool) -> str | None:
    """The kind from an episode's `can_measures`; None for a success."""
    if success:
        return None
    if m["min_z"] < CAN_GONE_Z:
        return "left the workspace"
    if m["max_lift"] < LIFT:
        if m["max_push"] > PUSH:
            return "pushed"
        return "not reached" if m["min_reach"] > REACH else "reached, not lifted"
    if m["final_lift"] < LIFT:
        return "dropped"
    return "held at the horizon" if m["final_reach"] <= HOLD else "set down off target"


def kind_fractions(episodes, by: list[str]):
    """Per group of `by` (a pandas frame with success and kind columns): rollouts, failures and the fraction of
    the failures of each kind (KINDS order, kinds no failure had included as 0)."""
    import pandas as pd

    rows = []
    for key, g in episodes.groupby(by, sort=False):
        fails = g[~g.success.astype(bool)]
        row = dict(zip(by, key if isinstance(key, tuple) else (key,), strict=True))
        row.update(rollouts=len(g), failures=len(fails))
        for k in KINDS:
            row[k] = float((fails.kind == k).mean()) if len(fails) else 0.0
        rows.append(row)
    return pd.DataFrame(rows)


# Recorded rollouts of a sweep's policies (recipes/lowdim_can/failure_modes.py): one record per run,
# results/failure_modes/runs/<run_id>.json (rows) + .npz (float16 traces), made from the sweep's own rollout seeds
# so every outcome can be checked against the sweep's record of the same policy.
TRACE_KEYS = ("can_pos", "reach")  # [T + 1, 3] can position, [T + 1] gripper-to-can distance


def record_run(sweep: str | Path, root: str | Path | None, run_id: str, out: str | Path, workers: int = 2,
               log=print) -> Path:
    """Roll a finished sweep run's final policy out on the sweep's rollout seeds with traces, classify each
    failure, and write out/runs/<run_id>.json and .npz (skipped when they exist). Raises if an outcome differs
    from the sweep's record (the rollouts are seeded: a difference means another policy or another simulator)."""
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.errors import ForkError
    from lerobot_fork.experiments.lowdim_sweep import _checkpoints
    from lerobot_fork.provenance import code_revision, environment
    from lerobot_fork.rollout import run_rollouts

    out = Path(out) / "runs"  # root: the sweep's source dataset (its env_args); None: the env's defaults
    target = out / f"{run_id}.json"
    if target.is_file():
        return target
    run = Path(sweep) / "runs" / run_id
    rec_path = run / "result.json"
    if not rec_path.is_file():
        raise ForkError("the sweep run has not finished", file=rec_path)
    rec = json.loads(rec_path.read_text())
    checkpoints = _checkpoints(run / "train")
    if not checkpoints:
        raise ForkError("no checkpoint (the run's policy was cleaned)", file=run / "train")
    step, policy = checkpoints[-1]
    first, last = rec["rollout_seeds"]
    seeds = list(range(first, last + 1))
    env_cfg = RobosuiteCanEnvConfig(env_args_path=None if root is None else str(root), episode_length=rec["config"]["horizon"])
    t = time.perf_counter()
    results = run_rollouts(policy, seeds, env_cfg=env_cfg, n_workers=workers, record=True)
    sweep_eps = {e["seed"]: e for e in rec["episodes"]}
    rows, arrays = [], {}
    for result, trace in results:
        ref = sweep_eps[result.seed]
        if (result.success, result.final_digest) != (ref["success"], ref["final_digest"]):
            raise ForkError(f"seed {result.seed}: success {result.success} / digest {result.final_digest[:12]}, "
                            f"the sweep recorded {ref['success']} / {ref['final_digest'][:12]}", file=rec_path)
        env_state = trace["obs"]["environment_state"]
        measures = can_measures(env_state)
        rows.append({"seed": result.seed, "success": result.success, "steps": result.steps,
                     "kind": kind_of(measures, result.success), **measures})
        arrays[f"{result.seed}/can_pos"] = np.asarray(env_state[:, CAN_POS], np.float16)
        arrays[f"{result.seed}/reach"] = np.linalg.norm(env_state[:, CAN_TO_EEF], axis=1).astype(np.float16)
    record = {"run_id": run_id, "method": rec["method"], "split_seed": rec["split_seed"],
              "train_pairs": rec["train_pairs"], "checkpoint_step": step,
              "sweep_record_code_revision": rec["code_revision"], "sweep_success": rec["success"],
              "outcomes_equal_sweep": True, "episodes": rows, "code_revision": code_revision(),
              "environment": environment(), "seconds": time.perf_counter() - t}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{run_id}.{os.getpid()}.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, out / f"{run_id}.npz")
    tmp = target.with_name(f".{target.name}.partial")
    tmp.write_text(json.dumps(record, indent=1))
    os.replace(tmp, target)
    log(f"{run_id}: {len(rows)} rollouts, success {np.mean([r['success'] for r in rows]):.2f} (as the sweep "
        f"recorded), {record['seconds']:.0f} s")
    return target


def read_records(folder: str | Path):
    """(episodes frame: one row per recorded rollout with its run's method, split seed and train pairs, its kind
    sorted from its measures by `kind_of`; {(run_id, seed): {trace key: array}}) from folder/runs/*.json and .npz."""
    import pandas as pd

    rows, traces = [], {}
    for path in sorted(Path(folder, "runs").glob("*.json")):
        rec = json.loads(path.read_text())
        meta = {k: rec[k] for k in ("run_id", "method", "split_seed", "train_pairs")}
        with np.load(path.with_suffix(".npz")) as data:
            for key in data.files:
                seed, name = key.split("/")
                traces.setdefault((rec["run_id"], int(seed)), {})[name] = data[key].astype(np.float64)
        for r in rec["episodes"]:
            m = dict(r)
            if "final_reach" not in m:  # records made before it was measured: from the float16 trace
                m["final_reach"] = float(traces[(rec["run_id"], int(r["seed"]))]["reach"][-1])
            rows.append({**meta, **m, "kind": kind_of(m, bool(r["success"]))})  # the rule as it is now
    return pd.DataFrame(rows), traces


def failure_modes_markdown(episodes) -> str:
    """failure_modes.md: per recorded run (train-pair count, method, split seed), the kinds of its failures
    (fractions of its failures)."""
    from lerobot_fork.experiments.stats import to_markdown

    table = kind_fractions(episodes.sort_values(["train_pairs", "split_seed"], kind="stable"),
                           ["train_pairs", "split_seed", "method"])
    table.insert(4, "success", 1 - table.failures / table.rollouts)
    return ("# What the failed rollouts did with the can\n\n"
            "Generated by `python recipes/lowdim_can/report.py` from `failure_modes/runs/` (recorded by "
            "`recipes/lowdim_can/failure_modes.py`: each run's final policy rolled out again on the sweep's own "
            f"rollout seeds, {len(episodes)} rollouts, every outcome equal to the sweep's record). One row per run; "
            "kinds as fractions of its failures; definitions in `lerobot_fork.experiments.failure_modes`; plots: "
            "`fig3_failure_kinds.png`, `fig4_failure_traces.png`.\n\n" + to_markdown(table) + "\n")
