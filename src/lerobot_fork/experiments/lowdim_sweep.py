"""The low-dimensional reproduction sweep (paper Sec. IV-V): for every split seed x train-pair count x method,
curate the paired dataset with the method's rule, train BC-RNN-GMM through `lerobot-fork train` (lerobot-train
with our plugins), evaluate closed-loop success in robosuite, and write the paper's tables and figures.

Each run lives in `<out>/runs/<run_id>/` and is finished when its `result.json` exists; a killed sweep resumes
by skipping finished runs and restarting unfinished ones from scratch. Every result records the run's config,
seeds, the curated dataset's hash and the lerobot-fork version. A committed results folder keeps only the
records, flattened to `runs/<run_id>.json`; `read_runs` reads both layouts.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from lerobot_fork import __version__
from lerobot_fork.errors import ForkError
from lerobot_fork.provenance import code_revision, environment

METHOD_RULES = {  # paper name -> curation rule
    "BC-all": "bc_all",
    "BC-success": "bc_success",
    "CoP-prefix": "cop_prefix",
    "Midpoint-prefix": "midpoint_prefix",
    "Shuffled-prefix": "shuffled_prefix",
    "Global-median-prefix": "global_median_prefix",
    "BC-success-equal-transitions": "bc_success_equal_transitions",
    "Mismatched-fork-prefix": "mismatched_fork_prefix",
    "CoP+16": "late+16",
    "CoP-prefix-paper": "cop_prefix",
}
# Methods mined with their own fork preset and alignment instead of the sweep's (`SweepConfig.preset`, `align`):
# the paper's rule beside the default detector in one sweep.
METHOD_PRESETS = {"CoP-prefix-paper": ("paper", "time")}
COMPARISONS = [("CoP-prefix", "BC-all"), ("CoP-prefix", "BC-success"), ("CoP-prefix", "Midpoint-prefix"),
               ("CoP-prefix", "Shuffled-prefix"), ("BC-success", "BC-all"),
               ("CoP-prefix", "Global-median-prefix"), ("CoP-prefix", "BC-success-equal-transitions"),
               ("CoP+16", "CoP-prefix"), ("CoP-prefix", "CoP-prefix-paper"), ("CoP-prefix-paper", "BC-success")]


@dataclass(frozen=True)
class SweepConfig:
    repo_id: str  # the paired LeRobotDataset (converted with `lerobot-fork convert robomimic`)
    root: str
    out: str  # sweep folder
    methods: tuple = ("BC-all", "BC-success", "CoP-prefix", "Midpoint-prefix", "Shuffled-prefix")
    split_seeds: tuple = (0, 1, 2)
    train_pairs: tuple = (80,)
    preset: str = "paper"  # fork-miner preset for CoP-derived rules (METHOD_PRESETS name their own)
    align: str | None = "time"  # that preset's alignment; None = the preset's own
    # policy and trainer (lerobot-train arguments)
    rnn_hidden_dim: int = 400
    rnn_num_layers: int = 2
    lr: float = 1e-4
    batch_size: int = 100
    steps: int = 30_000  # 300 epochs x 100 steps in the paper
    extra_train_args: tuple = ()
    # evaluation
    rollouts: int = 50
    horizon: int = 400
    eval_seed: int = 100_000  # rollout seeds are eval_seed + 0 .. rollouts-1, the same for every run
    workers: int = 2  # rollout worker processes per run
    parallel_runs: int = 1  # runs trained and evaluated at once (each with `threads` torch threads)
    threads: int | None = None  # torch threads of a training run (None: torch's default)
    # learning curve: extra checkpoints of these methods (split seed 0 only), each evaluated with curve_rollouts
    curve_methods: tuple = ("BC-success",)
    curve_points: int = 0
    curve_rollouts: int = 20
    # keep those checkpoints (else only the final policy is kept): early-checkpoint policies for the runtime
    # monitor's evaluation (issue 15), which fail more often than the final ones
    keep_checkpoints: bool = False
    device: str = "cpu"
    notes: dict = field(default_factory=dict)

    def __post_init__(self):
        unknown = [m for m in self.methods if m not in METHOD_RULES]
        if unknown:
            raise ForkError(f"unknown methods {unknown}; known: {list(METHOD_RULES)}")


def run_id(n_train: int, seed: int, method: str) -> str:
    return f"n{n_train}_s{seed}_{method}"


def dataset_hash(root: Path) -> str:
    """sha256 over the curated dataset's data and meta files (names and bytes), report excluded."""
    h = hashlib.sha256()
    for p in sorted(Path(root).rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and rel.parts[0] in ("data", "meta"):
            h.update(str(rel).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _pair_ids(root: Path) -> list[int]:
    from lerobot_fork.curation.pairs import pair_episodes
    from lerobot_fork.datasets.sidecar import read_sidecar

    return [p[0] for p in pair_episodes(read_sidecar(root)["episodes"]).pairs]


def _train(cfg: SweepConfig, data_root: Path, repo_id: str, out: Path, seed: int, save_freq: int) -> float:
    cmd = [sys.executable, "-m", "lerobot_fork.cli", "train", f"--dataset.repo_id={repo_id}",
           f"--dataset.root={data_root}", "--policy.type=bc_rnn_gmm", f"--policy.device={cfg.device}",
           "--policy.push_to_hub=false", f"--policy.rnn_hidden_dim={cfg.rnn_hidden_dim}",
           f"--policy.rnn_num_layers={cfg.rnn_num_layers}", f"--policy.optimizer_lr={cfg.lr}",
           f"--batch_size={cfg.batch_size}", f"--steps={cfg.steps}", f"--save_freq={save_freq}",
           "--save_checkpoint=true", "--num_workers=0", "--wandb.enable=false", f"--seed={seed}",
           f"--log_freq={max(1, min(1000, cfg.steps // 10))}", f"--output_dir={out}", *cfg.extra_train_args]
    t = time.perf_counter()
    log = out.parent / "train.log"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    if cfg.threads:
        env.update(OMP_NUM_THREADS=str(cfg.threads), MKL_NUM_THREADS=str(cfg.threads))
    with open(log, "w") as fh:
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
    if proc.returncode != 0:
        raise ForkError(f"training failed (exit {proc.returncode}); see {log}", file=log)
    return time.perf_counter() - t


def _evaluate(cfg: SweepConfig, policy_dir: Path, n: int) -> list[dict]:
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.rollout import run_rollouts

    env_cfg = RobosuiteCanEnvConfig(env_args_path=str(cfg.root), episode_length=cfg.horizon)
    results = run_rollouts(policy_dir, seeds=range(cfg.eval_seed, cfg.eval_seed + n), env_cfg=env_cfg,
                           n_workers=cfg.workers)
    return [asdict(r) for r in results]


def _checkpoints(train_dir: Path) -> list[tuple[int, Path]]:
    ck = train_dir / "checkpoints"
    out = []
    for d in sorted(ck.iterdir()) if ck.is_dir() else []:
        if d.name.isdigit() and (d / "pretrained_model" / "config.json").is_file():
            out.append((int(d.name), d / "pretrained_model"))
    return out


def run_one(cfg: SweepConfig, n_train: int, seed: int, method: str) -> dict:
    from lerobot_fork.core import split_pairs
    from lerobot_fork.curation.curate import CurateConfig, curate

    rid = run_id(n_train, seed, method)
    run_dir = Path(cfg.out) / "runs" / rid
    result_path = run_dir / "result.json"
    if result_path.is_file():
        return json.loads(result_path.read_text())
    if run_dir.exists():  # an unfinished run: start it again
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    t0 = time.perf_counter()
    root = Path(cfg.root)
    train_ids, held = split_pairs(_pair_ids(root), n_train, seed)
    data_root = run_dir / "data"
    preset, align = METHOD_PRESETS.get(method, (cfg.preset, cfg.align))
    cur = curate(cfg.repo_id, root, f"local/{rid}", data_root,
                 CurateConfig(rule=METHOD_RULES[method], preset=preset, align=align, seed=seed,
                              train_pairs=tuple(train_ids)), report=False, progress=False)
    curve = method in cfg.curve_methods and seed == cfg.split_seeds[0] and cfg.curve_points > 0
    save_freq = max(1, cfg.steps // cfg.curve_points) if curve else cfg.steps
    train_s = _train(cfg, data_root, f"local/{rid}", run_dir / "train", seed, save_freq)
    checkpoints = _checkpoints(run_dir / "train")
    if not checkpoints or checkpoints[-1][0] != cfg.steps:
        raise ForkError(f"no checkpoint at step {cfg.steps}", file=run_dir / "train")
    t = time.perf_counter()
    episodes = _evaluate(cfg, checkpoints[-1][1], cfg.rollouts)
    eval_s = time.perf_counter() - t
    learning_curve = []
    if curve:
        for step, path in checkpoints[:-1]:
            eps = _evaluate(cfg, path, cfg.curve_rollouts)
            learning_curve.append({"step": step, "rollouts": len(eps), "success": sum(e["success"] for e in eps) / len(eps)})
        learning_curve.append({"step": cfg.steps, "rollouts": len(episodes),
                               "success": sum(e["success"] for e in episodes) / len(episodes)})
    for _, path in checkpoints[:-1] if not cfg.keep_checkpoints else []:
        shutil.rmtree(path.parent, ignore_errors=True)  # keep only the final policy
    result = {
        "run_id": rid, "method": method, "rule": METHOD_RULES[method], "split_seed": seed, "train_pairs": n_train,
        "train_pair_ids": train_ids, "held_out_pair_ids": held, "success": sum(e["success"] for e in episodes) / len(episodes),
        "rollouts": len(episodes), "rollout_seeds": [cfg.eval_seed, cfg.eval_seed + cfg.rollouts - 1],
        "episodes": episodes, "learning_curve": learning_curve,
        "curated": {"episodes": cur.summary["episodes_out"], "frames": cur.summary["frames_out"],
                    "kept_fraction_of_failed": cur.summary["kept_fraction_of_failed"],
                    "dataset_sha256": dataset_hash(data_root), "config_hash": cur.summary["config_hash"],
                    "curation_hash": cur.summary["curation_hash"], "preset": preset, "align": align,
                    "fallback_rate": cur.summary.get("fallback_rate"),
                    "fork_error": cur.summary.get("fork_error")},  # mined vs the generator's forks, train pairs
        "source_dataset_sha256": json.loads((root / "meta" / "lerobot_fork.json").read_text())["source"]["sha256"],
        "config": asdict(cfg), "lerobot_fork_version": __version__, "code_revision": code_revision(),
        "environment": environment(), "seconds": {"train": train_s, "eval": eval_s, "total": time.perf_counter() - t0},
    }
    tmp = result_path.with_suffix(".partial")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, result_path)
    shutil.rmtree(data_root / "data", ignore_errors=True)  # the frames can be rebuilt from the table and seed
    return result


def run_sweep(cfg: SweepConfig, log=print) -> pd.DataFrame:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "sweep_config.json"
    def comparable(d: dict) -> dict:  # keep_checkpoints off is left out: older folders resume as they were
        return {k: v for k, v in d.items() if k != "keep_checkpoints" or v}

    config = comparable(json.loads(json.dumps(asdict(cfg))))
    old = comparable(json.loads(saved.read_text())) if saved.is_file() else config
    if old != config:
        diff = sorted(k for k in set(old) | set(config) if old.get(k) != config.get(k))
        raise ForkError(f"this sweep folder was started with another config (differs in {diff}); resume with the "
                        "same settings or use a new --out", file=saved)
    saved.write_text(json.dumps(config, indent=1))
    plan = [(n, s, m) for n in cfg.train_pairs for s in cfg.split_seeds for m in cfg.methods]
    if cfg.parallel_runs > 1:
        import concurrent.futures
        import multiprocessing

        with concurrent.futures.ProcessPoolExecutor(cfg.parallel_runs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(run_one, cfg, n, s, m): run_id(n, s, m) for n, s, m in plan}
            for k, fut in enumerate(concurrent.futures.as_completed(futures)):
                r = fut.result()
                log(f"[{k + 1}/{len(plan)}] {futures[fut]}: success {r['success']:.2f} ({r['rollouts']} rollouts), "
                    f"{r['seconds']['total']:.0f} s")
                write_outputs(cfg)
        return collect_runs(out)
    for k, (n, s, m) in enumerate(plan):
        done = (out / "runs" / run_id(n, s, m) / "result.json").is_file()
        log(f"[{k + 1}/{len(plan)}] {run_id(n, s, m)}{' (done)' if done else ''}")
        r = run_one(cfg, n, s, m)
        log(f"    success {r['success']:.2f} ({r['rollouts']} rollouts), {r['seconds']['total']:.0f} s")
        write_outputs(cfg)
    return collect_runs(out)


def read_runs(out: Path) -> list[dict]:
    """The run records of a sweep folder, sorted by run id: `runs/<id>/result.json` (a live sweep) and
    `runs/<id>.json` (a committed results folder). A run id found in both layouts is an error."""
    runs = Path(out) / "runs"
    paths = sorted(runs.glob("*/result.json")) + sorted(runs.glob("*.json"))
    records = {}
    for p in paths:
        r = json.loads(p.read_text())
        if r["run_id"] in records:
            raise ForkError(f"run {r['run_id']} is recorded twice (runs/<id>.json and runs/<id>/result.json)", file=p)
        records[r["run_id"]] = r
    return [records[k] for k in sorted(records)]


RUN_COLUMNS = ["run_id", "method", "split_seed", "train_pairs", "success", "rollouts"]  # runs.csv


def runs_frame(records: list[dict]) -> pd.DataFrame:
    """One row per run: RUN_COLUMNS and the curated dataset's kept fraction of failed transitions."""
    rows = [{**{k: r[k] for k in RUN_COLUMNS},
             "kept_fraction_of_failed": r.get("curated", {}).get("kept_fraction_of_failed", float("nan"))}
            for r in records]
    return pd.DataFrame(rows, columns=[*RUN_COLUMNS, "kept_fraction_of_failed"])


def collect_runs(out: Path) -> pd.DataFrame:
    return runs_frame(read_runs(out))


FORK_COLUMNS = ["pairs", "median_abs", "within_8", "late_4", "late_8", "worst_late", "worst_early", "kept_prefork"]


def _cuts_at_forks(rule: str) -> bool:
    """A rule whose cut follows the mined forks (the others mine too, but keep or cut regardless of them)."""
    return rule in ("cop_prefix", "mismatched_fork_prefix") or rule.startswith("late+")


def fork_accuracy_frame(records: list[dict]) -> pd.DataFrame:
    """One row per run whose rule cuts at the mined forks on data with true forks: the detector's accuracy on the run's
    train failures (`curate`'s summary, mined fork vs the generator's), with the run's preset."""
    rows = [{"run_id": r["run_id"], "method": r["method"], "train_pairs": r["train_pairs"],
             "split_seed": r["split_seed"], "preset": r["curated"].get("preset"),
             "truth": r["curated"]["fork_error"].get("truth"),
             **{k: r["curated"]["fork_error"].get(k) for k in FORK_COLUMNS}}
            for r in records if (r.get("curated") or {}).get("fork_error") and _cuts_at_forks(r.get("rule", ""))]
    return pd.DataFrame(rows)


def fork_accuracy_markdown(frame: pd.DataFrame) -> str:
    """Per train-pair count and method: runs, the preset, and the mean over runs of each accuracy figure."""
    from lerobot_fork.experiments.stats import to_markdown

    means = frame.groupby(["train_pairs", "method", "preset", "truth"], sort=True)[FORK_COLUMNS[1:]].mean()
    table = frame.groupby(["train_pairs", "method", "preset", "truth"], sort=True).size().rename("runs").to_frame()
    return to_markdown(table.join(means).reset_index())


def learning_curves(records: list[dict]) -> pd.DataFrame:
    """One row per checkpoint of every run with a learning curve: method, run_id, step, rollouts, success."""
    return pd.DataFrame([{"method": r["method"], "run_id": r["run_id"], **c}
                         for r in records for c in r.get("learning_curve", [])])


def sweep_comparisons(methods) -> list[tuple[str, str]]:
    """The paper's paired comparisons (COMPARISONS) between methods of this sweep."""
    return [(a, b) for a, b in COMPARISONS if a in methods and b in methods]


def sweep_outputs(records: list[dict], methods) -> tuple[dict[str, str], list[tuple]]:
    """The tables of a sweep, {file name: text}, and its figures, [(file name, plot function, data)]:
    results.md / .csv, paired.csv (per split seed), paired_rollouts.csv (over split seed and initial state),
    runs.csv, learning_curve.csv, Fig. 1, Fig. 2 (several train-pair counts) and the learning curve."""
    from lerobot_fork.experiments.figures import (
        plot_learning_curve,
        plot_success_per_method,
        plot_success_vs_pairs,
    )
    from lerobot_fork.experiments.stats import (
        paired_comparisons,
        results_markdown,
        results_table,
        rollout_paired_comparisons,
        to_markdown,
    )

    runs = runs_frame(records)
    table = results_table(runs)
    paired = paired_comparisons(runs, sweep_comparisons(methods))
    # the same comparisons paired over (split seed, initial state): bootstrap CI and p, McNemar (stats.py says
    # which to put weight on)
    by_state = rollout_paired_comparisons(records, sweep_comparisons(methods))
    texts = {"runs.csv": runs[RUN_COLUMNS].to_csv(index=False), "results.csv": table.to_csv(index=False),
             "paired.csv": paired.to_csv(index=False), "paired_rollouts.csv": by_state.to_csv(index=False),
             "results.md": results_markdown(table, paired) + "\n## Paired over (split seed, initial state)\n\n"
             + to_markdown(by_state)}
    forks = fork_accuracy_frame(records)
    if not forks.empty:  # the detector each CoP-derived run mined with, against the generator's forks
        texts["fork_accuracy.csv"] = forks.to_csv(index=False)
        texts["results.md"] += ("\n## Fork accuracy of each run's detector (its train failures, mined vs true fork; "
                                "mean over runs)\n\n" + fork_accuracy_markdown(forks))
    figures = [("fig1_success_per_method.png", plot_success_per_method, runs)]
    if runs.train_pairs.nunique() > 1:
        figures.append(("fig2_success_vs_train_pairs.png", plot_success_vs_pairs, table))
    curves = learning_curves(records)
    if not curves.empty:
        texts["learning_curve.csv"] = curves.to_csv(index=False)
        figures.append(("learning_curve.png", plot_learning_curve, curves))
    return texts, figures


def write_outputs(cfg: SweepConfig) -> None:
    """results.md / .csv, paired.csv, runs.csv and the figures, from every finished run so far."""
    out = Path(cfg.out)
    records = read_runs(out)
    if not records:
        return
    texts, figures = sweep_outputs(records, cfg.methods)
    for name, text in texts.items():
        (out / name).write_text(text)
    for name, plot, data in figures:
        plot(data, out / name)
