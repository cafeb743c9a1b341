"""The sweep's figures: success per method with runs as dots (paper Fig. 1), success against train-pair count
(Fig. 2), and success against training steps (learning curve)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _save(fig, path: Path):
    tmp = Path(path).with_name(f".{Path(path).stem}.partial.png")
    fig.tight_layout()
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
