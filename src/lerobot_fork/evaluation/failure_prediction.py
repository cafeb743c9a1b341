"""Metrics for runtime failure prediction (issue 15's evaluation protocol), on per-step score traces.

A detector gives each episode a score trace s[0..T-1] (higher: more likely failing) and alarms at the first step
with s(t) > threshold. Per detector, over episodes labelled failed / succeeded:
- TPR (failures alarmed), TNR (successes not alarmed), balanced accuracy (their mean);
- AUROC of the episode's maximum score (threshold-free), with its ROC curve;
- length-matched AUROC: each failure's trace cut to each success's length before its maximum is taken, so a
  score that only grows with time (failures run to the horizon, successes stop when they succeed) gets 0.5;
- detection time of the alarmed failures: the alarm step as a fraction of the episode's length, and in steps
  before a failure event where one is known.
Thresholds come from calibration successes through `core.monitor.conformal_threshold` (the same split-conformal
rule for every detector). Baseline traces: `running_mean` of a per-step score (the policy's negative
log-likelihood, an RND error) and `elapsed_steps` (length only).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import mannwhitneyu

from lerobot_fork.core.monitor import conformal_threshold
from lerobot_fork.errors import ForkError


def running_mean(values, window: int) -> np.ndarray:
    """Mean of the last `window` values at each step (fewer at the start): [T] -> [T]; causal."""
    v = np.asarray(values, np.float64)
    if window < 1:
        raise ForkError(f"window must be >= 1, got {window}")
    c = np.concatenate([[0.0], np.cumsum(v)])
    t = np.arange(1, len(v) + 1)
    lo = np.maximum(t - window, 0)
    return (c[t] - c[lo]) / (t - lo)


def elapsed_steps(length: int) -> np.ndarray:
    """The length-only score: s(t) = t + 1."""
    return np.arange(1, int(length) + 1, dtype=np.float64)


def first_alarm(trace, threshold: float) -> int | None:
    over = np.flatnonzero(np.asarray(trace) > threshold)
    return int(over[0]) if over.size else None


def auroc(failed_scores, success_scores) -> float:
    """P(score of a failure > score of a success) + 0.5 P(tie): the Mann-Whitney U over n1 n0."""
    f, s = np.asarray(failed_scores, np.float64), np.asarray(success_scores, np.float64)
    if not f.size or not s.size:
        return float("nan")
    return float(mannwhitneyu(f, s, alternative="two-sided").statistic / (f.size * s.size))


def roc_curve(failed_scores, success_scores) -> tuple[np.ndarray, np.ndarray]:
    """(false-positive rate, true-positive rate) at every distinct threshold, from (0, 0) to (1, 1)."""
    f, s = np.asarray(failed_scores, np.float64), np.asarray(success_scores, np.float64)
    cuts = np.unique(np.concatenate([f, s]))[::-1]
    fpr = np.array([0.0, *[(s >= c).mean() for c in cuts]])
    tpr = np.array([0.0, *[(f >= c).mean() for c in cuts]])
    return fpr, tpr


def length_matched_auroc(failed_traces: Sequence, success_traces: Sequence) -> float:
    """Over every (failure, success) pair: P(max of the failure's first len(success) scores > the success's
    max) + 0.5 P(tie). A failure shorter than the success is taken whole."""
    if not failed_traces or not success_traces:
        return float("nan")
    s_len = np.array([len(s) for s in success_traces])
    s_max = np.array([np.max(s) for s in success_traces])
    total = 0.0
    for f in failed_traces:
        prefix_max = np.maximum.accumulate(np.asarray(f, np.float64))  # [T_f]
        fm = prefix_max[np.minimum(s_len, len(prefix_max)) - 1]  # [n_s]
        total += (fm > s_max).sum() + 0.5 * (fm == s_max).sum()
    return float(total / (len(failed_traces) * len(success_traces)))


def detector_metrics(traces: Sequence, failed: Sequence[bool], threshold,
                     event_steps: Sequence[int | None] | None = None) -> dict:
    """TPR, TNR, balanced accuracy, AUROC, length-matched AUROC, detection times (see the module doc).
    threshold: one for all episodes, or one per episode (episodes pooled over calibrations)."""
    failed = np.asarray(failed, bool)
    if len(traces) != len(failed):
        raise ForkError(f"{len(traces)} traces for {len(failed)} labels")
    thresholds = np.broadcast_to(np.asarray(threshold, np.float64), (len(traces),))
    maxima = np.array([np.max(t) for t in traces])
    alarms = [first_alarm(t, thr) for t, thr in zip(traces, thresholds, strict=True)]
    alarmed = np.array([a is not None for a in alarms])
    n_f, n_s = int(failed.sum()), int((~failed).sum())
    tpr = float(alarmed[failed].mean()) if n_f else float("nan")
    tnr = float((~alarmed[~failed]).mean()) if n_s else float("nan")
    caught = [k for k in np.flatnonzero(failed) if alarms[k] is not None]
    fractions = [alarms[k] / len(traces[k]) for k in caught]
    lead = []
    if event_steps is not None:
        lead = [event_steps[k] - alarms[k] for k in caught if event_steps[k] is not None]
    f_tr = [traces[k] for k in np.flatnonzero(failed)]
    s_tr = [traces[k] for k in np.flatnonzero(~failed)]
    return {
        "episodes": len(failed), "failures": n_f, "successes": n_s,
        "tpr": tpr, "tnr": tnr, "balanced_accuracy": 0.5 * (tpr + tnr),
        "auroc": auroc(maxima[failed], maxima[~failed]),
        "auroc_length_matched": length_matched_auroc(f_tr, s_tr),
        "detection_fraction_mean": float(np.mean(fractions)) if fractions else float("nan"),
        "detection_fraction_median": float(np.median(fractions)) if fractions else float("nan"),
        "steps_before_event_median": float(np.median(lead)) if lead else float("nan"),
        "alarmed_before_event": float(np.mean(np.asarray(lead) > 0)) if lead else float("nan"),
        "events": len(lead),
    }


def calibrated_threshold(calibration_traces: Sequence, alpha: float) -> float:
    """The split-conformal threshold on the maxima of calibration successes' traces."""
    return conformal_threshold(np.array([np.max(t) for t in calibration_traces]), alpha)


def band(calibration_traces: Sequence, alpha: float, floor: float = 1e-3) -> dict:
    """A time-varying threshold (as FAIL-Detect and FIPER calibrate one per step), valid at the episode level by
    split conformal: the calibration successes split in two by order (even: shape, odd: level); from the first
    half the per-step mean m(t) and standard deviation sd(t) over the episodes still running at t (held at their
    last value past the longest), sd floored at `floor` times the half's overall sd; then tau = the conformal
    quantile at alpha of max_t (s(t) - m(t)) / sd(t) over the second half. Alarm when s(t) > m(t) + tau sd(t).
    -> {"mean": [L], "sd": [L], "tau": float}."""
    shape, level = list(calibration_traces[0::2]), list(calibration_traces[1::2])
    if not shape:
        raise ForkError("a band needs calibration episodes")
    length = max(len(t) for t in shape)
    padded = np.full((len(shape), length), np.nan)
    for k, t in enumerate(shape):
        padded[k, :len(t)] = t
    mean, sd = np.nanmean(padded, 0), np.nanstd(padded, 0)
    sd = np.maximum(sd, floor * max(float(np.nanstd(padded)), 1e-12))
    b = {"mean": mean, "sd": sd}
    tau = calibrated_threshold([standardized(t, b) for t in level], alpha)
    return {**b, "tau": tau}


def standardized(trace, b: dict) -> np.ndarray:
    """(s(t) - m(t)) / sd(t), the band's m and sd held at their last value past its length."""
    s = np.asarray(trace, np.float64)
    idx = np.minimum(np.arange(len(s)), len(b["mean"]) - 1)
    return (s - b["mean"][idx]) / b["sd"][idx]
