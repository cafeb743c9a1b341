"""Development look at a phase-conditioned stall score for the runtime monitor (issue 15; development split only).

Phase p(t): the median over the followed references of the aligned frame j*(t) / (length - 1)
(`core.monitor.episode_scores`' "aligned"), in `--bins` bins; dwell(t): steps since the bin last changed; the
stall score d(t) = dwell(t) / q_b, q_b the 95th percentile of the longest dwell in bin b over half of the
successful calibration rollouts (even positions). The other half sets conformal thresholds at alpha for d alone
and for the monitor's S alone, and at alpha / 2 each for their union (alarm when either passes). Prints the
issue's metrics on the test rollouts for the three.

    HF_HUB_OFFLINE=1 python scripts/dev/monitor_dwell.py outputs/monitor_eval_s0_dev_early --split-seed 0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from monitor_lag import scored_rollouts  # the same scored rollouts


def dwell(bins: np.ndarray) -> np.ndarray:
    """Steps since the phase bin last changed, per step."""
    out = np.zeros(len(bins))
    for t in range(1, len(bins)):
        out[t] = out[t - 1] + 1 if bins[t] == bins[t - 1] else 0.0
    return out


def fit_q(items, bins: int) -> np.ndarray:
    """q_b: the 95th percentile over (bins [T], dwell [T]) pairs of the longest dwell in bin b (>= 1; 1 if unseen)."""
    q = np.ones(bins)
    for k in range(bins):
        longest = [d[b == k].max() for b, d in items if (b == k).any()]
        q[k] = max(np.quantile(longest, 0.95), 1.0) if longest else 1.0
    return q


def main(argv=None) -> int:
    from lerobot_fork.evaluation.failure_prediction import calibrated_threshold, detector_metrics

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path, help="a monitor_eval output folder (with rollouts/ and libraries/)")
    ap.add_argument("--split-seed", type=int, default=0)
    ap.add_argument("--bins", type=int, default=20)
    ap.add_argument("--alpha", type=float, default=0.05)
    a = ap.parse_args(argv)
    lib, rollouts = scored_rollouts(a.folder, a.split_seed)
    eps = []
    for r in rollouts:
        sc = r["scores"]
        phase = np.median(sc["aligned"] / (lib.lengths[sc["refs"]] - 1), axis=1)
        b = np.minimum((phase * a.bins).astype(int), a.bins - 1)
        eps.append({"cal": r["calibration"], "ok": r["success"], "b": b, "dwell": dwell(b), "S": sc["score"]})
    cal = [e for e in eps if e["cal"] and e["ok"]]
    fit, held = cal[::2], cal[1::2]
    q = fit_q([(e["b"], e["dwell"]) for e in fit], a.bins)
    for e in eps:
        e["d"] = e["dwell"] / q[e["b"]]
    test = [e for e in eps if not e["cal"]]
    failed = np.array([not e["ok"] for e in test])
    tS, tD = (calibrated_threshold([e[k] for e in held], a.alpha / 2) for k in ("S", "d"))
    for name, traces, thr in (
            ("S alone", [e["S"] for e in test], calibrated_threshold([e["S"] for e in held], a.alpha)),
            ("stall d alone", [e["d"] for e in test], calibrated_threshold([e["d"] for e in held], a.alpha)),
            ("union", [np.maximum(e["S"] / tS, e["d"] / tD) for e in test], 1.0)):
        m = detector_metrics(traces, failed, thr)
        print(f"{name}: BA {m['balanced_accuracy']:.3f} (TPR {m['tpr']:.3f}, TNR {m['tnr']:.3f}), AUROC "
              f"{m['auroc']:.3f}, length-matched {m['auroc_length_matched']:.3f}, detection "
              f"{m['detection_fraction_mean']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
