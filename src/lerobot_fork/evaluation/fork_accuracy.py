"""`lerobot-fork evaluate-forks`: error of the mined failure fork tau_f against the recorded true fork, per
failure mode, per miner preset and per alignment.

Two recorded truths (docs/fork_accuracy.md, "Which fork is true"): `command_fork` (default), the first step at
which the failure's noise-free command leaves the expert's at the same observation, and `true_fork`, the step
at which the failure behaviour takes over. They differ where the behaviour switch changes nothing at first
(wrong_bin lifting like the expert, a miss re-aim while the position command is clipped)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_fork.core import get_preset
from lerobot_fork.core.config import default_preset
from lerobot_fork.core.detectors import mine
from lerobot_fork.curation.pairs import pair_episodes
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class ForkAccuracy:
    per_pair: pd.DataFrame  # one row per (preset, align, pair): tau_f, true_fork, command_fork, error vs truth
    summary: pd.DataFrame  # one row per (preset, align, failure_mode incl. "all")
    calibrations: dict = field(default_factory=dict)  # preset -> what a self-calibrating detector learned (auto)


def summarize_errors(errors: np.ndarray, truth: np.ndarray | None = None, keep: np.ndarray | None = None) -> dict:
    """Accuracy of mined forks (errors = mined - true, [P]), with safety apart from waste: late errors keep
    post-fork frames (unsafe), early ones lose pre-fork frames (wasted data). With the true forks and the kept
    lengths [P]: the fraction of truly pre-fork failure frames kept, and of the kept frames that are post-fork.

    >>> d = summarize_errors(np.array([0, 10, -6]), truth=np.array([20, 20, 30]), keep=np.array([20, 30, 24]))
    >>> d["late_8"], d["worst_late"], d["worst_early"], round(d["kept_prefork"], 3), round(d["kept_postfork"], 3)
    (0.333, 10, -6, 0.914, 0.135)
    """
    errors = np.asarray(errors)
    a = np.abs(errors)
    out = {"pairs": len(a), "median_abs": float(np.median(a)), "mean_abs": float(a.mean()),
           "within_4": float(np.mean(a <= 4)), "within_8": float(np.mean(a <= 8)), "max_abs": int(a.max()),
           "beyond_20": int(np.sum(a > 20)), "mean_signed": float(np.mean(errors)),
           "late_4": round(float(np.mean(errors > 4)), 3), "late_8": round(float(np.mean(errors > 8)), 3),
           "worst_late": int(max(errors.max(), 0)), "worst_early": int(min(errors.min(), 0))}
    if truth is not None and keep is not None:
        truth, keep = np.asarray(truth), np.asarray(keep)
        pre = np.minimum(keep, truth)  # [P] kept frames before the fork
        out["kept_prefork"] = float(pre.sum() / max(truth.sum(), 1))
        out["kept_postfork"] = float((keep - pre).sum() / max(keep.sum(), 1))
    return out


TRUTHS = ("command_fork", "true_fork")


def evaluate_forks(repo_id: str, root: Path, presets=None, aligns=("time", "dtw"), *, space="state",
                   encoder=None, encoder_weights=None, cameras=None, device="cpu", quaternion_continuity=True,
                   truth="command_fork", progress=True) -> ForkAccuracy:
    from lerobot_fork.curation.observations import mining_arrays
    from lerobot_fork.datasets.sidecar import read_sidecar
    from lerobot_fork.latent.observation_space import open_dataset

    root = Path(root)
    presets = (default_preset(space),) if presets is None else presets
    dataset = open_dataset(root, repo_id)
    sidecar = read_sidecar(root)
    records = sidecar["episodes"]
    pairs = pair_episodes(records, file=root / "meta" / "lerobot_fork.json").pairs
    if truth not in TRUTHS:
        raise ForkError(f"truth must be one of {TRUTHS}, found {truth!r}")
    where = root / "meta" / "lerobot_fork.json"
    labelled = [(pid, s, f) for pid, s, f, _ in pairs if records[f].get("true_fork") is not None
                and records[f]["true_fork"] >= 0]
    if not labelled:
        raise ForkError("no failure episode carries a true fork (sidecar key true_fork); generate the data with "
                        "`lerobot-fork generate can-paired` and convert it", file=where, key="true_fork")
    for _, _, f in labelled:
        if records[f].get(truth) is None or records[f][truth] < 0:
            raise ForkError(f"failure episode has no {truth} (generator version 1 files lack command_fork: "
                            "regenerate, or pass --truth true_fork)", file=where, episode=f, key=truth)
    truth_pairs = labelled
    obs, act = mining_arrays(dataset, sidecar, space=space, encoder=encoder, encoder_weights=encoder_weights,
                             cameras=cameras, device=device, quaternion_continuity=quaternion_continuity,
                             progress=progress)
    arrays = [(obs[s], act[s], obs[f], act[f]) for _, s, f in truth_pairs]
    roles = _action_roles(dataset)
    successes = [(obs[r["episode_index"]], act[r["episode_index"]]) for r in records if r["role"] == "success"]
    rows, calibrations = [], {}
    for preset in presets:
        base = get_preset(preset)
        free = "align" in base.knobs()  # auto: DTW only
        for align in (aligns if free else (base.align,)):
            config = base.replace(align=align) if free else base
            forks = mine(arrays, config, [pid for pid, _, _ in truth_pairs], successes=successes, **roles)
            if forks.calibration is not None:
                calibrations[preset] = forks.calibration.as_report()
            for k, (pid, s, f) in enumerate(truth_pairs):
                true = int(records[f][truth])
                rows.append({"preset": preset, "align": align, "space": space,
                         "quaternion_continuity": quaternion_continuity, "pair_id": int(pid),
                             "failure_episode": int(f), "failure_mode": records[f].get("failure_mode") or "unknown",
                             "tf": int(forks.tf[k]), "tau_f": int(forks.tau_f[k]), "truth": truth,
                             "true_fork": int(records[f]["true_fork"]), "command_fork": records[f].get("command_fork"),
                             "error": int(forks.tau_f[k]) - true, "keep_len": int(forks.keep_len[k]),
                             "fallback": bool(forks.fallback[k])})
    per_pair = pd.DataFrame(rows)
    summary = []
    for (preset, align), group in per_pair.groupby(["preset", "align"], sort=False):
        for mode, sub in [("all", group), *sorted(group.groupby("failure_mode"))]:
            summary.append({"preset": preset, "align": align, "space": space, "truth": truth, "failure_mode": mode,
                            **summarize_errors(sub["error"].to_numpy(), (sub["tau_f"] - sub["error"]).to_numpy(),
                                               sub["keep_len"].to_numpy()),
                            "fallback_rate": float(sub["fallback"].mean())})
    return ForkAccuracy(per_pair, pd.DataFrame(summary), calibrations)


def _action_roles(dataset) -> dict:
    """Continuous and discrete action columns (curation.roles: the roles file, else inferred from the values)."""
    from lerobot_fork.curation.roles import column_roles

    roles = column_roles(dataset)
    return {"continuous_actions": roles.continuous_action_columns, "discrete_actions": roles.discrete_action_columns}


def write_fork_accuracy(result: ForkAccuracy, out_dir: Path) -> Path:
    """Write per_pair.csv, summary.csv, summary.md, summary.json and fork_accuracy.png into `out_dir`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result.per_pair.to_csv(out_dir / "per_pair.csv", index=False)
    result.summary.to_csv(out_dir / "summary.csv", index=False)
    (out_dir / "summary.json").write_text(json.dumps(result.summary.to_dict(orient="records"), indent=1))
    (out_dir / "summary.md").write_text(_markdown(result.summary))

    combos = list(result.summary[["preset", "align"]].drop_duplicates().itertuples(index=False, name=None))
    modes = [m for m in result.summary["failure_mode"].unique()]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    width = 0.8 / max(1, len(combos))
    for c, (preset, align) in enumerate(combos):
        sub = result.summary[(result.summary["preset"] == preset) & (result.summary["align"] == align)].set_index("failure_mode")
        x = np.arange(len(modes)) + c * width
        axes[0].bar(x, [sub.loc[m, "within_8"] if m in sub.index else np.nan for m in modes], width,
                    label=f"{preset}/{align}")
        err = result.per_pair[(result.per_pair["preset"] == preset) & (result.per_pair["align"] == align)]["error"]
        axes[1].hist(np.clip(err, -40, 40), bins=np.arange(-40.5, 41.5, 1), histtype="step", lw=1.2,
                     label=f"{preset}/{align}")
    axes[0].set_xticks(np.arange(len(modes)) + 0.4 - width / 2, modes)
    axes[0].set_ylabel("fraction of failures within 8 steps")
    axes[0].set_ylim(0, 1.05)
    axes[0].axhline(0.97, color="k", ls=":", lw=1)
    axes[0].legend(fontsize=7, frameon=False)
    axes[1].set_xlabel(f"mined tau_f - {result.summary['truth'].iloc[0]} (steps, clipped to +-40)")
    axes[1].set_ylabel("failures")
    axes[1].legend(fontsize=7, frameon=False)
    fig.tight_layout()
    tmp = out_dir / ".fork_accuracy.partial.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out_dir / "fork_accuracy.png")
    return out_dir


def _markdown(summary: pd.DataFrame) -> str:
    cols = ["preset", "align", "truth", "failure_mode", "pairs", "median_abs", "mean_abs", "within_4", "within_8", "max_abs",
            "beyond_20", "mean_signed", "late_4", "late_8", "worst_late", "worst_early", "kept_prefork",
            "kept_postfork", "fallback_rate"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in summary[cols].itertuples(index=False):
        lines.append("| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r) + " |")
    return "\n".join(lines) + "\n"
