"""The sweep's figures: success per method with runs as dots (paper Fig. 1), success against train-pair count
(Fig. 2), and success against training steps (learning curve)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _save(fig, path: Path, rect=(0, 0, 1, 1)):
    tmp = Path(path).with_name(f".{Path(path).stem}.partial.png")
    fig.tight_layout(rect=rect)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def plot_success_per_method(runs, path: Path):
    counts = sorted(runs.train_pairs.unique())
    n = max(counts)
    sub = runs[runs.train_pairs == n]
    methods = list(dict.fromkeys(sub.method))
    fig, ax = plt.subplots(figsize=(1.3 * len(methods) + 2, 3.6))
    rng = np.random.default_rng(0)
    for k, m in enumerate(methods):
        x = sub[sub.method == m].success.to_numpy(float)
        se = x.std(ddof=1) / np.sqrt(len(x)) if len(x) > 1 else 0.0
        ax.bar(k, x.mean(), yerr=se, color=f"C{k}", alpha=0.6, capsize=4)
        ax.scatter(k + rng.uniform(-0.15, 0.15, len(x)), x, color="k", s=14, zorder=3)
    ax.set_xticks(range(len(methods)), methods, rotation=20, ha="right")
    ax.set_ylabel("closed-loop success")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"{n} train pairs: mean +- s.e., dots = runs", fontsize=9)
    _save(fig, path)


def plot_success_vs_pairs(table, path: Path):
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for k, (m, g) in enumerate(table.groupby("method", sort=False)):
        g = g.sort_values("train_pairs")
        ax.errorbar(g.train_pairs, g["mean"], yerr=[g["mean"] - g.ci95_low, g.ci95_high - g["mean"]],
                    marker="o", capsize=3, label=m, color=f"C{k}")
    ax.set_xlabel("train pairs")
    ax.set_ylabel("closed-loop success (95 % CI)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, frameon=False)
    _save(fig, path)


def plot_learning_curve(curves, path: Path):
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for k, (rid, g) in enumerate(curves.groupby("run_id")):
        g = g.sort_values("step")
        ax.plot(g.step, g.success, marker="o", label=rid, color=f"C{k}")
    ax.set_xlabel("training steps")
    ax.set_ylabel("closed-loop success")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, frameon=False)
    _save(fig, path)


_KIND_COLORS = {"left the workspace": "C3", "pushed": "C1", "not reached": "C4", "reached, not lifted": "C5",
                "dropped": "C0", "set down off target": "C6", "held at the horizon": "C8"}  # failure kinds (experiments.failure_modes)


def plot_failure_kinds(episodes, path: Path):
    """Stacked bars per run (method and split seed; one panel per train-pair count): success and each failure kind
    as fractions of its rollouts (`experiments.failure_modes`)."""
    from lerobot_fork.experiments.failure_modes import KINDS, kind_fractions

    table = kind_fractions(episodes.sort_values("split_seed", kind="stable"), ["train_pairs", "method", "split_seed"])
    counts = sorted(table.train_pairs.unique())
    fig, axes = plt.subplots(1, len(counts), figsize=(5.2 * len(counts), 3.6), squeeze=False)
    colors = ["C2", *(_KIND_COLORS[k] for k in KINDS)]
    for ax, n in zip(axes[0], counts, strict=True):
        sub = table[table.train_pairs == n]
        share = sub.failures / sub.rollouts
        left = 1 - share
        y = np.arange(len(sub))
        ax.barh(y, left, color=colors[0], label="success")
        for k, kind in enumerate(KINDS):
            width = sub[kind] * share
            ax.barh(y, width, left=left, color=colors[k + 1], label=kind)
            left = left + width
        ax.set_yticks(y, [f"{m}, seed {k} ({r})" for m, k, r in zip(sub.method, sub.split_seed, sub.rollouts,
                                                                    strict=True)], fontsize=8)
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.set_xlabel("fraction of rollouts")
        ax.set_title(f"{n} train pairs", fontsize=9)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, frameon=False, loc="upper center", ncol=4)
    _save(fig, path, rect=(0, 0, 1, 0.86))


def plot_failure_traces(data, path: Path):
    """One row per recorded run: the can's height above its start and the gripper's distance to the can against
    the step, failures coloured by kind, successes in light grey."""
    episodes, traces = data
    runs = episodes.sort_values(["train_pairs", "split_seed"], kind="stable").drop_duplicates("run_id")
    fig, axes = plt.subplots(len(runs), 2, figsize=(9, 1.6 * len(runs) + 0.7), squeeze=False, sharex=True)
    for (lift_ax, reach_ax), run in zip(axes, runs.itertuples(), strict=True):
        for row in episodes[episodes.run_id == run.run_id].itertuples():
            trace, ok = traces[(row.run_id, row.seed)], bool(row.success)
            style = {"lw": 0.5, "alpha": 0.3, "color": "0.7"} if ok else {"lw": 0.9, "alpha": 0.8,
                                                                          "color": _KIND_COLORS[row.kind]}
            z = trace["can_pos"][:, 2]
            lift_ax.plot(z - z[0], **style)
            reach_ax.plot(trace["reach"], **style)
        name = f"{run.method}, {run.train_pairs} pairs, split seed {run.split_seed}"
        lift_ax.set_title(f"{name}: can lift (m)", fontsize=7)
        reach_ax.set_title(f"{name}: gripper to can (m)", fontsize=7)
        reach_ax.set_ylim(0, 0.5)
        for ax in (lift_ax, reach_ax):
            ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("step", fontsize=8)
    handles = [plt.Line2D([], [], color="0.7", label="success")] + [
        plt.Line2D([], [], color=c, label=k) for k, c in _KIND_COLORS.items()]
    fig.legend(handles=handles, fontsize=7, frameon=False, loc="upper center", ncol=4)
    _save(fig, path, rect=(0, 0, 1, 1 - 0.6 / (1.6 * len(runs) + 0.7)))
