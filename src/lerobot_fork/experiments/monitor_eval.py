"""Issue 15's evaluation protocol: the runtime fork monitor against the policy's own likelihood, an RND score and
episode length, on recorded closed-loop rollouts of the closed-loop sweep's policies.

1. Rollouts (`record_rollouts`): every policy (a sweep run's final checkpoint) from the same seeded initial
   states: `calibration_seeds` and `test_seeds`; each episode keeps what the policy saw before each step, what
   it did and the log-likelihood of that action under its GMM (bc_rnn_gmm's `last_action_log_prob`).
2. Detectors, each a per-step score trace (`score_traces`), every one causal (step t uses steps <= t only):
   - fork-monitor: `core.monitor`'s CUSUM S over the library built from the split's curated dataset
     (`library_method`'s truncation table: train successes and mined failure prefixes; it calibrates its own
     threshold on the held-out successful demonstrations: calibration "demos");
   - fork-stall: the monitor's stall term d (steps dwelt in the aligned phase bin over the library successes'
     dwell there), and fork-monitor+stall, the monitor's alarm rule: S or d over its threshold, each calibrated
     at alpha / 2; its trace max(S / tau_S, d / tau_d) alarms above 1 (libraries with `phase_bins` > 0);
   - policy-nll: the running mean over `window` steps of -log p(action) under the policy's GMM (the analogue of
     FAIL-Detect's logpZO);
   - rnd: the running mean of an RND error on the observation, fit on the library's successful frames;
   - length: the elapsed steps (a score that only measures length).
3. Thresholds: split conformal at `alpha` on the successful calibration rollouts of all policies of the split
   (calibration "rollouts", the same rule for every detector; for fork-monitor+stall, at alpha / 2 per term, as
   `core.monitor.calibrate_threshold` sets them); metrics on the test rollouts
   (`evaluation.failure_prediction.detector_metrics`).
Records (`write_records`): episodes.json (one row per episode), traces.npz (float32 traces), record.json
(config, thresholds, library provenance, code revision, environment). `report.py` builds the tables and plots
from them alone.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_fork.core.monitor import conformal_threshold
from lerobot_fork.errors import ForkError
from lerobot_fork.evaluation.failure_prediction import (
    band,
    calibrated_threshold,
    detector_metrics,
    elapsed_steps,
    first_alarm,
    roc_curve,
    running_mean,
    standardized,
)
from lerobot_fork.experiments.failure_modes import CAN_Z, LIFT
from lerobot_fork.monitor.rnd import RNDConfig
from lerobot_fork.provenance import code_revision, environment

DETECTORS = ("fork-monitor", "policy-nll", "rnd", "length")
STALL, UNION = "fork-stall", "fork-monitor+stall"  # recorded by libraries with the stall term
# A reference, not a detector: it reads the can's true height, which no deployed monitor has (not_lifted_trace).
PRIVILEGED = "not-lifted (privileged)"


@dataclass(frozen=True)
class MonitorEvalConfig:
    sweep: str  # a closed-loop sweep folder (recipes/lowdim_can/sweep.py) with its runs' checkpoints
    repo_id: str  # the sweep's source dataset
    root: str
    out: str
    train_pairs: int = 50
    split_seeds: tuple = (0,)
    methods: tuple = ("BC-all", "CoP+16", "CoP-prefix", "BC-success")  # the policies rolled out
    library_method: str = "CoP-prefix"  # whose truncation table builds the library (its mined forks)
    test_seeds: tuple = (200_000, 50)  # (first, count): the same initial states for every policy
    calibration_seeds: tuple = (300_000, 25)
    alpha: float = 0.05
    step_cap: float = 2.0  # the fork monitor's cap on a step's divergence (core.monitor.MonitorConfig)
    phase_bins: int = 20  # the fork monitor's stall term (core.monitor.MonitorConfig; 0: none)
    window: int = 10  # running-mean steps of the per-step baselines (0.5 s at 20 Hz; fixed before any rollout)
    horizon: int = 400
    workers: int = 2
    rnd: RNDConfig = field(default_factory=RNDConfig)
    # std (radians) of the seeded arm-joint perturbation of the test starts (RobosuiteCanEnvConfig.init_perturbation):
    # failures from perturbed initial states. 0: none (robosuite's starts).
    test_perturbation: float = 0.0
    # the same for the calibration starts: a conformal threshold bounds false alarms only on starts drawn like its
    # calibration's, so perturbed test starts want perturbed calibration starts (the draws differ: other seeds).
    calibration_perturbation: float = 0.0

    def seeds(self, which: str) -> list[int]:
        first, count = self.calibration_seeds if which == "calibration" else self.test_seeds
        return list(range(first, first + count))


def checkpoint_step(method: str) -> str:
    """"METHOD@STEP" (an early checkpoint of the method's run) -> "STEP"; a plain method (its final policy) -> ""."""
    return method.partition("@")[2]


def run_dir(cfg: MonitorEvalConfig, seed: int, method: str) -> Path:
    """The sweep run of a method; "METHOD@STEP" (an early checkpoint of it) is the same run."""
    from lerobot_fork.experiments.lowdim_sweep import run_id

    return Path(cfg.sweep) / "runs" / run_id(cfg.train_pairs, seed, method.partition("@")[0])


def policy_name(cfg: MonitorEvalConfig, seed: int, method: str) -> str:
    """A rolled-out policy's name: its run's, with "@STEP" for an early checkpoint."""
    step = checkpoint_step(method)
    return run_dir(cfg, seed, method).name + (f"@{step}" if step else "")


def policy_path(cfg: MonitorEvalConfig, seed: int, method: str) -> Path:
    """The run's last checkpoint, or for "METHOD@STEP" the one at STEP (sweep.py --keep-checkpoints keeps them)."""
    ck = run_dir(cfg, seed, method) / "train" / "checkpoints"
    steps = sorted(int(d.name) for d in ck.iterdir() if d.name.isdigit()) if ck.is_dir() else []
    if not steps:
        raise ForkError("no checkpoint (the sweep run has not finished or was cleaned)", file=ck)
    step = checkpoint_step(method)
    if step and (not step.isdigit() or int(step) not in steps):
        raise ForkError(f"no checkpoint at step {step!r} (kept: {steps}; sweep.py --keep-checkpoints keeps the "
                        "learning curve's)", file=ck)
    return ck / f"{int(step) if step else steps[-1]:06d}" / "pretrained_model"


def record_rollouts(cfg: MonitorEvalConfig, seed: int, method: str, log=print) -> Path:
    """Roll the policy out on the calibration and test seeds -> out/rollouts/<run>.npz (resumable per policy; a
    file that lacks some of the config's seeds, e.g. after `calibration_seeds` grew, gets only those rolled out
    and merged in: an episode depends on its seed alone)."""
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.rollout import run_rollouts

    name = policy_name(cfg, seed, method)
    path = Path(cfg.out) / "rollouts" / f"{name}.npz"
    have = {int(k.split("/", 1)[0]) for k in np.load(path).files} if path.is_file() else set()
    todo = [(which, std, [s for s in cfg.seeds(which) if s not in have])
            for which, std in (("calibration", cfg.calibration_perturbation), ("test", cfg.test_perturbation))]
    if not any(seeds for _, _, seeds in todo):
        return path
    arrays = dict(np.load(path)) if have else {}  # the recorded episodes, kept as they are
    env_cfg = RobosuiteCanEnvConfig(env_args_path=str(cfg.root), episode_length=cfg.horizon)
    t = time.perf_counter()
    policy = policy_path(cfg, seed, method)
    out = [r for _, std, seeds in todo if seeds
           for r in run_rollouts(policy, seeds, env_cfg=replace(env_cfg, init_perturbation=std),
                                 n_workers=cfg.workers, record=True)]
    for result, trace in out:
        key = str(result.seed)
        for k, v in trace["obs"].items():
            arrays[f"{key}/obs/{k}"] = v
        arrays[f"{key}/action"], arrays[f"{key}/log_prob"] = trace["action"], trace["log_prob"]
        arrays[f"{key}/success"] = np.array(result.success)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)
    log(f"{name}: {len(out)} rollouts{f' added to {len(have)}' if have else ''}, success "
        f"{np.mean([r.success for r, _ in out]):.2f}, {time.perf_counter() - t:.0f} s")
    return path


def _episodes(path: Path) -> dict[int, dict]:
    data = np.load(path)
    eps: dict[int, dict] = {}
    for key in data.files:
        seed, rest = key.split("/", 1)
        ep = eps.setdefault(int(seed), {"obs": {}})
        if rest.startswith("obs/"):
            ep["obs"][rest[4:]] = data[key]
        else:
            ep[rest] = data[key]
    return eps


def build_split_library(cfg: MonitorEvalConfig, seed: int):
    """(library, its folder, RND scorer) for one split seed, from the library method's truncation table."""
    from lerobot_fork.core.monitor import MonitorConfig
    from lerobot_fork.monitor.library_io import (
        dataset_episodes,
        library_from_dataset,
        load_library,
        save_library,
    )
    from lerobot_fork.monitor.rnd import RNDScorer

    table = run_dir(cfg, seed, cfg.library_method) / "data" / "meta" / "lerobot_fork_truncation.parquet"
    lib_dir = Path(cfg.out) / "libraries" / f"s{seed}"
    data = dataset_episodes(cfg.repo_id, cfg.root, table)
    if not lib_dir.is_dir():
        library, provenance = library_from_dataset(
            cfg.repo_id, cfg.root, table, MonitorConfig(alpha=cfg.alpha, step_cap=cfg.step_cap,
                                                        phase_bins=cfg.phase_bins), data=data)
        save_library(library, lib_dir, provenance)
    successes = [o for (o, _), ok in zip(data["references"], data["is_success"], strict=True) if ok]
    return load_library(lib_dir), lib_dir, RNDScorer.fit(successes, cfg.rnd)


def episode_inputs(episode: dict, obs_keys) -> tuple[np.ndarray, np.ndarray]:
    """(x [T, D], a [T, A]) of a recorded episode: what the policy saw before each step (the library's observation
    keys, in order) and what it did."""
    x = np.concatenate([np.asarray(episode["obs"][k], np.float64).reshape(len(episode["obs"][k]), -1)
                        for k in obs_keys], axis=1)[:-1]
    return x, np.asarray(episode["action"], np.float64)


def score_traces(library, obs_keys, rnd, episode: dict, window: int) -> dict[str, np.ndarray]:
    """Each detector's per-step trace for one recorded episode (observations before each action)."""
    from lerobot_fork.core.monitor import episode_scores

    x, a = episode_inputs(episode, obs_keys)
    monitor = episode_scores(library, x, a)
    stall = {STALL: monitor["stall"]} if library.has_stall else {}
    return {"fork-monitor": monitor["score"], **stall,
            "policy-nll": running_mean(-np.asarray(episode["log_prob"], np.float64), window),
            "rnd": running_mean(rnd.score(x), window),
            "length": elapsed_steps(len(a))}


def not_lifted_trace(can_z) -> np.ndarray:
    """s(t) = t + 1 until the can, as the policy saw it before step t, is first LIFT above its start height; 0
    from then on. Calibrated like a detector, it shows how early waiting for the lift can call a failure when some
    successes lift late (can_z [T + 1]: the height before each step and after the last)."""
    z = np.asarray(can_z, np.float64)[:-1]
    s = np.arange(1, len(z) + 1, dtype=np.float64)
    up = np.flatnonzero(z - z[0] >= LIFT)
    if up.size:
        s[up[0]:] = 0.0
    return s


def union_thresholds(episodes: pd.DataFrame, traces: dict, alpha: float) -> dict:
    """{split seed: (tau_S, tau_d)}: fork-monitor's and fork-stall's conformal thresholds at alpha / 2 each on the
    split's successful calibration rollouts ((inf, inf) when they are too few for alpha / 2)."""
    out = {}
    for seed, eps in episodes.groupby("split_seed"):
        cal = eps[(eps.set == "calibration") & eps.success].episode
        try:
            out[seed] = tuple(calibrated_threshold([traces[f"{e}/{det}"] for e in cal], alpha / 2)
                              for det in ("fork-monitor", STALL))
        except ForkError:
            out[seed] = (float("inf"), float("inf"))
    return out


def _union_trace(s, d, taus) -> np.ndarray:
    """max(S / tau_S, d / tau_d): above 1 exactly when S > tau_S or d > tau_d (tau > 0: a conformal quantile of
    nonnegative maxima; one at 0 alarms at any S or d above 0, as its threshold does)."""
    return np.maximum(s / max(taus[0], 1e-12), d / max(taus[1], 1e-12))


def scored_traces(episodes: pd.DataFrame, traces: dict, record: dict) -> tuple[tuple, dict]:
    """(every score reported, traces with the derived ones added: the privileged reference's from the recorded can
    heights; with the stall term, fork-monitor+stall's under the rollout-calibrated thresholds and, keyed
    "<episode>/fork-monitor+stall@demos", under the library's)."""
    extra = {f"{e}/{PRIVILEGED}": not_lifted_trace(traces[f"{e}/can_z"]) for e in episodes.episode
             if f"{e}/{PRIVILEGED}" not in traces}  # metrics_frame passes on traces thresholds() has completed
    stall = len(episodes) and f"{episodes.episode.iloc[0]}/{STALL}" in traces
    if stall and f"{episodes.episode.iloc[0]}/{UNION}" not in traces:
        taus = union_thresholds(episodes, traces, record["config"]["alpha"])
        for e, seed in zip(episodes.episode, episodes.split_seed, strict=True):
            s, d = traces[f"{e}/fork-monitor"], traces[f"{e}/{STALL}"]
            lib = record["libraries"][str(seed)]["union"]
            extra[f"{e}/{UNION}"] = _union_trace(s, d, taus[seed])
            extra[f"{e}/{UNION}@demos"] = _union_trace(s, d, (lib["threshold"], lib["stall_threshold"]))
    scores = (DETECTORS[0], STALL, UNION, *DETECTORS[1:]) if stall else DETECTORS
    return (*scores, PRIVILEGED), {**traces, **extra}


def failure_event(episode: dict, env_key: str = "environment_state") -> int | None:
    """First step whose observation has the can below the bins (it left the workspace), or None."""
    from lerobot_fork.sim.expert import CAN_GONE_Z

    z = np.asarray(episode["obs"][env_key])[1:, CAN_Z]  # after each step
    below = np.flatnonzero(z < CAN_GONE_Z)
    return int(below[0]) if below.size else None


FAILURE_KINDS = ("never lifted", "left the workspace", "dropped", "held at the horizon")


def failure_kind(episode: dict, env_key: str = "environment_state") -> str | None:
    """What a failed rollout did with the can (None for a success): never lifted; left the workspace (below the
    bins); dropped (lifted, back down by the end); held at the horizon (still up). The coarse kinds of
    `failure_modes.failure_kind`."""
    from lerobot_fork.experiments.failure_modes import COARSE
    from lerobot_fork.experiments.failure_modes import failure_kind as fine_kind

    kind = fine_kind(episode["obs"][env_key], bool(episode["success"]))
    return None if kind is None else COARSE[kind]


def run_eval(cfg: MonitorEvalConfig, log=print) -> Path:
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.monitor.library_io import observation_keys

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "config.json"
    config = json.loads(json.dumps(asdict(cfg)))
    for key in ("test_perturbation", "calibration_perturbation"):
        if not config[key]:
            config.pop(key)  # folders started before the option existed resume as they were
    if saved.is_file() and json.loads(saved.read_text()) != config:
        raise ForkError("this folder was started with another config; use a new --out", file=saved)
    saved.write_text(json.dumps(config, indent=1))
    rows, traces, libraries, policies = [], {}, {}, {}
    features_map = RobosuiteCanEnvConfig().features_map
    for seed in cfg.split_seeds:
        paths = {m: record_rollouts(cfg, seed, m, log) for m in cfg.methods}
        for m in cfg.methods:
            result = run_dir(cfg, seed, m) / "result.json"
            sweep_record = json.loads(result.read_text()) if result.is_file() else {}
            step = checkpoint_step(m)  # an early checkpoint: the sweep's learning-curve point at its step
            curve = {str(c["step"]): c for c in sweep_record.get("learning_curve", [])}
            policies[policy_name(cfg, seed, m)] = {
                "checkpoint": str(policy_path(cfg, seed, m)),
                "sweep_success": curve.get(step, {}).get("success") if step else sweep_record.get("success"),
                "sweep_rollouts": curve.get(step, {}).get("rollouts") if step else sweep_record.get("rollouts"),
                "curated_dataset_sha256": sweep_record.get("curated", {}).get("dataset_sha256"),
                "code_revision": sweep_record.get("code_revision")}
        library, lib_dir, rnd = build_split_library(cfg, seed)
        keys = observation_keys(lib_dir, features_map)
        libraries[seed] = {"folder": str(lib_dir.relative_to(out)), "threshold": library.threshold,
                           "threshold_info": {k: v for k, v in library.threshold_info.items()
                                              if not k.endswith("calibration_maxima")},
                           "references": len(library.lengths), "obs_keys": keys}
        if library.has_stall:  # fork-monitor alone at alpha; the library's own rule at alpha / 2 per term
            libraries[seed]["threshold"] = conformal_threshold(library.threshold_info["calibration_maxima"], cfg.alpha)
            libraries[seed]["union"] = {"threshold": library.threshold, "stall_threshold": library.stall_threshold}
        for m, path in paths.items():
            for ep_seed, ep in sorted(_episodes(path).items()):
                which = "calibration" if ep_seed in cfg.seeds("calibration") else "test"
                eid = f"{policy_name(cfg, seed, m)}/{ep_seed}"
                for det, tr in score_traces(library, keys, rnd, ep, cfg.window).items():
                    traces[f"{eid}/{det}"] = tr.astype(np.float32)
                rows.append({"episode": eid, "method": m, "split_seed": seed, "seed": ep_seed, "set": which,
                             "success": bool(ep["success"]), "steps": len(ep["action"]),
                             "event_step": failure_event(ep), "failure_kind": failure_kind(ep)})
                traces[f"{eid}/can_z"] = np.asarray(ep["obs"]["environment_state"])[:, CAN_Z].astype(np.float32)
    write_records(cfg, out, rows, traces, libraries, policies)
    return out


def write_records(cfg, out: Path, rows, traces, libraries, policies=None) -> None:
    tmp = out / f".traces.{os.getpid()}.npz"
    np.savez_compressed(tmp, **traces)
    os.replace(tmp, out / "traces.npz")
    (out / "episodes.json").write_text(json.dumps(rows, indent=0))
    record = {"config": asdict(cfg), "libraries": {str(k): v for k, v in libraries.items()},
              "policies": policies or {},
              "code_revision": code_revision(), "environment": environment()}
    (out / "record.json").write_text(json.dumps(record, indent=1))


def load_records(folder) -> tuple[pd.DataFrame, dict, dict]:
    folder = Path(folder)
    for name in ("episodes.json", "traces.npz", "record.json"):
        if not (folder / name).is_file():
            raise ForkError("missing record (run recipes/monitor_eval/run.py first)", file=folder / name)
    episodes = pd.DataFrame(json.loads((folder / "episodes.json").read_text()))
    data = np.load(folder / "traces.npz")
    traces = {k: data[k].astype(np.float64) for k in data.files}
    return episodes, traces, json.loads((folder / "record.json").read_text())


def thresholds(episodes: pd.DataFrame, traces: dict, record: dict) -> pd.DataFrame:
    """One row per (split seed, detector, calibration): the alarm threshold, or inf with the reason when the
    calibration set is too small for alpha."""
    alpha = record["config"]["alpha"]
    scores, traces = scored_traces(episodes, traces, record)
    taus = union_thresholds(episodes, traces, alpha) if UNION in scores else {}
    rows = []
    for seed, eps in episodes.groupby("split_seed"):
        cal = eps[(eps.set == "calibration") & eps.success]
        for det in scores:
            if det == UNION:  # thresholds per term at alpha / 2; the union's trace alarms above 1
                tau_s, tau_d = taus[seed]
                lib = record["libraries"][str(seed)]
                note = (f"S > {tau_s:.3f} or stall > {tau_d:.3f} (alpha / 2 each)" if np.isfinite(tau_s) else
                        f"{len(cal)} calibration successes cannot bound alpha / 2 = {alpha / 2}: at least "
                        f"{math.ceil(2 / alpha) - 1} are needed; no alarm")
                rows.append({"split_seed": seed, "detector": det, "calibration": "rollouts",
                             "threshold": 1.0 if np.isfinite(tau_s) else float("inf"),
                             "calibration_successes": len(cal), "note": note})
                rows.append({"split_seed": seed, "detector": det, "calibration": "demos", "threshold": 1.0,
                             "calibration_successes": lib["threshold_info"].get("calibration_attempts"),
                             "note": f"S > {lib['union']['threshold']:.3f} or stall > "
                                     f"{lib['union']['stall_threshold']:.3f} (alpha / 2 each)"})
                continue
            try:
                thr, why = calibrated_threshold([traces[f"{e}/{det}"] for e in cal.episode], alpha), ""
            except ForkError as e:
                thr, why = float("inf"), str(e)
            rows.append({"split_seed": seed, "detector": det, "calibration": "rollouts", "threshold": thr,
                         "calibration_successes": len(cal), "note": why})
            if det == "fork-monitor":
                info = record["libraries"][str(seed)]
                rows.append({"split_seed": seed, "detector": det, "calibration": "demos",
                             "threshold": info["threshold"],
                             "calibration_successes": info["threshold_info"].get("calibration_attempts"),
                             "note": ""})
    return pd.DataFrame(rows)


def metrics_frame(episodes: pd.DataFrame, traces: dict, record: dict) -> pd.DataFrame:
    """Metrics on the test rollouts per (split seed or "all", detector, calibration); "all" pools the splits,
    each episode alarmed at its own split's threshold. Calibration "rollouts-band": the time-varying threshold
    of `failure_prediction.band` on the same calibration successes (not for length, which has no spread)."""
    scores, traces = scored_traces(episodes, traces, record)
    thr = thresholds(episodes, traces, record)
    test = episodes[episodes.set == "test"]
    alpha = record["config"]["alpha"]
    scored = {}  # (detector, calibration) -> {split seed: (trace transform, threshold)}
    for row in thr.itertuples():
        scored.setdefault((row.detector, row.calibration), {})[row.split_seed] = (None, row.threshold)
    for seed, eps in episodes.groupby("split_seed"):
        cal = eps[(eps.set == "calibration") & eps.success].sort_values(["method", "seed"])
        # not length or the privileged reference (no spread to learn), not the union (its thresholds are per term)
        for det in (d for d in scores if d not in ("length", PRIVILEGED, UNION)):
            try:
                b = band([traces[f"{e}/{det}"] for e in cal.episode], alpha)
                scored.setdefault((det, "rollouts-band"), {})[seed] = (b, b["tau"])
            except ForkError:
                scored.setdefault((det, "rollouts-band"), {})[seed] = (None, float("inf"))
    rows = []
    for (det, calib), by_seed in sorted(scored.items(), key=lambda kv: (scores.index(kv[0][0]), kv[0][1])):
        groups = [(s, test[test.split_seed == s]) for s in sorted(by_seed)]
        if len(groups) > 1:
            groups.append(("all", test))
        for seed, eps in groups:
            tr = []
            for e, s in zip(eps.episode, eps.split_seed, strict=True):
                b = by_seed[s][0]
                key = f"{e}/{det}@demos" if (det, calib) == (UNION, "demos") else f"{e}/{det}"
                tr.append(traces[key] if b is None else standardized(traces[key], b))
            events = [None if pd.isna(v) else int(v) for v in eps.event_step]
            m = detector_metrics(tr, ~eps.success.to_numpy(), [by_seed[s][1] for s in eps.split_seed], events)
            rows.append({"split_seed": seed, "detector": det, "calibration": calib, **m})
    return pd.DataFrame(rows)


def _rollout_thresholds(episodes, traces, record):
    thr = thresholds(episodes, traces, record)
    return thr[thr.calibration == "rollouts"].set_index(["split_seed", "detector"]).threshold


def _alarmed(eps, det, traces, thr) -> int:
    return sum(first_alarm(traces[f"{e}/{det}"], thr[(s, det)]) is not None
               for e, s in zip(eps.episode, eps.split_seed, strict=True))


def alarmed_by_kind(episodes: pd.DataFrame, traces: dict, record: dict) -> pd.DataFrame:
    """One row per detector: for each failure kind, "alarmed / failures" of the test failures of that kind, at the
    detector's rollout-calibrated constant threshold of the episode's split (which failures a score catches)."""
    scores, traces = scored_traces(episodes, traces, record)
    thr = _rollout_thresholds(episodes, traces, record)
    failed = episodes[(episodes.set == "test") & ~episodes.success]
    rows = []
    for det in scores:
        row = {"detector": det}
        for kind in FAILURE_KINDS:
            eps = failed[failed.failure_kind == kind]
            if len(eps):
                row[kind] = f"{_alarmed(eps, det, traces, thr)} / {len(eps)}"
        rows.append(row)
    return pd.DataFrame(rows)


def alarmed_by_policy(episodes: pd.DataFrame, traces: dict, record: dict) -> pd.DataFrame:
    """One row per detector: for each rolled-out policy, "failures alarmed / failures, successes alarmed /
    successes" of its test rollouts at the same thresholds (whose failures a score catches, whose successes it
    calls wrongly)."""
    scores, traces = scored_traces(episodes, traces, record)
    thr = _rollout_thresholds(episodes, traces, record)
    test = episodes[episodes.set == "test"]
    rows = []
    for det in scores:
        row = {"detector": det}
        for m, eps in test.groupby("method", sort=False):
            f, ok = eps[~eps.success], eps[eps.success]
            row[m] = f"{_alarmed(f, det, traces, thr)}/{len(f)}, {_alarmed(ok, det, traces, thr)}/{len(ok)}"
        rows.append(row)
    return pd.DataFrame(rows)


def roc_points(episodes: pd.DataFrame, traces: dict, detector: str) -> tuple[np.ndarray, np.ndarray]:
    test = episodes[episodes.set == "test"]
    maxima = np.array([traces[f"{e}/{detector}"].max() for e in test.episode])
    ok = test.success.to_numpy()
    return roc_curve(maxima[~ok], maxima[ok])
