"""The curation report: the truncation table standalone, a fork table, a summary, and the paper's fork plots
(Fig. 3-5: histogram of normalized fork time, score curves with the selected fork marked)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from lerobot_fork.curation.truncation import truth_column, write_table


def write_report(folder: Path, table, forks: dict, summary: dict) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_table(table, folder, "truncation")
    fail = table[(table.role == "failure") & table.tau_f.notna()]
    cols = ["pair_id", "episode_index", "length", "tau_s", "tau_f", "fork_time", "keep_len", "fallback",
            "score_max", "true_fork", "command_fork", "failure_mode"]
    fail[cols].to_csv(folder / "forks.csv", index=False)
    _atomic_text(folder / "summary.json", json.dumps(summary, indent=1))
    _atomic_text(folder / "summary.md", _markdown(summary, fail[cols]))
    if len(fail):
        plot_fork_time_histogram(fail["fork_time"].astype(float).to_numpy(), folder / "fork_time_hist.png")
        column = truth_column(fail)
        truth = {int(r.pair_id): (None if pd.isna(v) else int(v)) for r, v in zip(fail.itertuples(), fail[column])}
        plot_score_curves(forks, folder / "score_curves.png", true_forks=truth)
    return folder


def _atomic_text(path: Path, text: str):
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def _markdown(summary: dict, forks) -> str:
    lines = [f"# lerobot-fork curation: rule `{summary['rule']}`, preset `{summary['preset']}`", ""]
    keys = ["pairs", "train_pairs", "episodes_in", "episodes_out", "frames_in", "frames_out",
            "kept_fraction_of_failed", "median_fork_time", "fallback_rate", "config_hash"]
    lines += ["| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {summary[k]:.3f} |" if isinstance(summary[k], float) else f"| {k} | {summary[k]} |"
              for k in keys]
    if "fork_error" in summary:
        fe = summary["fork_error"]
        lines += ["", f"Against the recorded {fe.get('truth', 'true_fork')}: "
                  + ", ".join(f"{k} {v:.3g}" for k, v in fe.items() if k != "truth")]
    if summary["unpaired"] or summary["skipped_pairs"]:
        lines += ["", "## Unpaired or skipped"]
        lines += [f"- episode {u['episode']} ({u['role']}): {u['reason']}" for u in summary["unpaired"]]
        lines += [f"- pair {s['pair_id']}: {s['reason']}" for s in summary["skipped_pairs"]]
    if summary.get("warnings"):
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in summary["warnings"]]
    lines += ["", "## Forks", "", forks.to_markdown(index=False) if hasattr(forks, "to_markdown") and _has_tabulate()
              else forks.to_csv(index=False)]
    return "\n".join(lines) + "\n"


def _has_tabulate() -> bool:
    try:
        import tabulate  # noqa: F401
    except ImportError:
        return False
    return True


def plot_fork_time_histogram(fork_time: np.ndarray, path: Path):
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.hist(fork_time, bins=np.linspace(0, 1, 21), color="tab:blue", alpha=0.8, edgecolor="white")
    ax.axvline(np.median(fork_time), color="k", ls="--", lw=1, label=f"median {np.median(fork_time):.2f}")
    ax.set_xlabel("normalized fork time in the failure (tau_f / T_f)")
    ax.set_ylabel("pairs")
    ax.legend(frameon=False)
    fig.tight_layout()
    _save(fig, path)


def pick_representative(forks: dict, k: int = 5) -> list:
    """Early, median and late fork, the sharpest and the broadest score peak (paper Fig. 5)."""
    ids = sorted(forks)
    times = np.array([forks[p].fork_time for p in ids])
    order = np.argsort(times, kind="stable")
    width = np.array([np.mean(forks[p].score > 0.5 * forks[p].score.max()) if forks[p].diverged else 1.0
                      for p in ids])
    picks = [ids[order[0]], ids[order[len(order) // 2]], ids[order[-1]], ids[int(np.argmin(width))],
             ids[int(np.argmax(width))]]
    seen = []
    for p in picks + ids:
        if p not in seen:
            seen.append(p)
    return seen[:k]


def plot_score_curves(forks: dict, path: Path, true_forks: dict | None = None, k: int = 5):
    picks = pick_representative(forks, k)
    labels = ["early", "median", "late", "sharp", "broad"]
    fig, axes = plt.subplots(len(picks), 1, figsize=(7, 1.9 * len(picks)), sharex=False, squeeze=False)
    for ax, pid, label in zip(axes[:, 0], picks, labels):
        f = forks[pid]
        x = np.arange(len(f.score))
        ax.plot(x, f.score, color="k", lw=1.6, label="smoothed score")
        ax.plot(x, f.score_raw, color="0.6", lw=0.8, label="raw score")
        twin = ax.twinx()
        for sig, color, name in ((f.d_a, "tab:orange", "d_a"), (f.d_o, "tab:green", "d_o"), (f.d_plus, "tab:purple", "d_+")):
            twin.plot(x, sig, color=color, lw=0.8, alpha=0.8, label=name)
        twin.set_yticks([])
        ax.axvline(f.tau_s, color="tab:red", ls="--", lw=1.2, label=f"fork tau_s={f.tau_s} (tau_f={f.tau_f})")
        true = (true_forks or {}).get(pid)
        if true is not None and true >= 0:
            # the true fork is in failure frames; mark the first success index aligned to it
            i = int(np.searchsorted(f.jmap, true))
            ax.axvline(i, color="tab:blue", ls=":", lw=1.2, label=f"true fork (tau_f={true})")
        ax.set_title(f"pair {pid} ({label}){' fallback' if f.fallback else ''}", fontsize=9)
        ax.set_ylabel("score", fontsize=8)
        handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
        ax.legend(handles=handles, fontsize=6, loc="upper left", ncol=3, frameon=False)
    axes[-1, 0].set_xlabel("success index i")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path):
    tmp = path.with_name(f".{path.stem}.partial.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
