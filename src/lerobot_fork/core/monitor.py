"""Runtime fork monitor (issue 15; not in the paper, which leaves runtime use open, Sec. VI): watch an attempt
while it runs and alarm when it leaves what successful attempts do, with the `auto` detector's signals.

Library: safe reference attempts (successes and the mined pre-fork prefixes of failures), with the units the
`auto` detector calibrates on the successes (`auto.calibrate`: one unit per observation and action column and
per divergence component, from success-vs-success comparisons), so the monitor holds no constant in any
dataset's units.

Per attempt (streaming, no look-ahead):
1. At reset, the `neighbours` references whose first observation is nearest the attempt's (scaled).
2. Each step t, for each of them, an open-begin-fixed, open-end DTW row over the reference's frames with steps
   (1,0) (1,1) (1,2) (the reference pauses, keeps pace or runs up to twice as fast): every path to (t, j) has
   t + 1 cells, so the aligned frame j*(t) = argmin_j D_t[j] compares costs of equal length.
3. e_k(t): the `auto` divergence of the step's observation and the action about to be taken against reference k
   around j*(t) (direction, size, command, state; each over its null unit; the largest), e(t) = min_k e_k(t):
   the step is as far from the library as from its nearest aligned reference.
4. Score S(t) = max(0, S(t-1) + min(e(t), step_cap) - 1), the one-sided CUSUM `auto` mines with, each step's
   evidence bounded (step_cap 2: S rises by at most 1 a step, as it falls by at most 1): S counts how long the
   attempt stays beyond the null rather than how far one column strays (a column the demonstrations hold nearly
   constant, such as the gripper's orientation, is hundreds of its units off in rollouts that still succeed);
   alarm when S(t) > threshold.
5. Stall term (`phase_bins` > 0): S does not see an attempt that stops where the references pass (the DTW lets a
   reference pause, so a stalled attempt aligns at zero divergence). Phase p(t): the median over the followed
   successful references of j*(t) / (length - 1) (a failure's prefix is left out: its length is its fork's, not
   the task's), in `phase_bins` bins; dwell(t): steps since the bin last changed; stall d(t) = dwell(t) / q_b,
   q_b the `dwell_quantile` of the longest dwell in bin b of the library's successes, each followed through the
   library without itself (leave-one-out, as the `auto` null compares successes with other successes). Alarm
   when S(t) > threshold or d(t) > stall_threshold.

Threshold (`calibrate_threshold`): split conformal on held-out successful attempts: with n of them, the
ceil((n + 1)(1 - alpha))-th smallest of their max_t S(t); a new successful attempt exchangeable with them then
raises an alarm with probability <= alpha. With the stall term, S and d each get their conformal threshold at
alpha / 2 (a union bound: a success alarms on either with probability <= alpha). Too few attempts for the rank
(1/alpha - 1, or 2/alpha - 1 with the stall term): no finite threshold, an error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from lerobot_fork.core.auto import AutoConfig, Calibration, calibrate, frame_components
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class MonitorConfig:
    neighbours: int = 5  # references followed per attempt (nearest initial observations)
    alpha: float = 0.05  # target false-alarm rate on successful attempts (conformal threshold)
    detector: AutoConfig = AutoConfig()  # units, tolerances and action_eps (the `auto` detector's)
    step_cap: float = 2.0  # e(t) is capped here before the CUSUM (inf: uncapped, libraries before this knob)
    phase_bins: int = 20  # the stall term's phase bins (0: no stall term, libraries saved before it)
    dwell_quantile: float = 0.95  # q_b: this quantile of the library successes' longest dwell in bin b

    def __post_init__(self):
        if self.neighbours < 1 or not 0.0 < self.alpha < 1.0:
            raise ForkError(f"neighbours >= 1 and alpha in (0, 1) required, got {self.neighbours}, {self.alpha}")
        if not self.step_cap > 1.0:
            raise ForkError(f"step_cap > 1 required (at 1 or below no step could raise the score), got {self.step_cap}")
        if self.phase_bins < 0 or not 0.0 < self.dwell_quantile <= 1.0:
            raise ForkError(f"phase_bins >= 0 and dwell_quantile in (0, 1] required, got {self.phase_bins}, "
                            f"{self.dwell_quantile}")
        if self.detector.phase_bins:
            raise ForkError("the monitor compares observations as they are: its detector config must have "
                            f"phase_bins 0 (the auto detector's projection), got {self.detector.phase_bins}",
                            key="detector.phase_bins")


@dataclass(frozen=True)
class Library:
    """Reference attempts, padded: obs [N, L, D] scaled by the null units, act [N, L, A] (continuous columns
    scaled), lengths [N]; what the null calibrated; the conformal threshold once calibrated."""

    obs: np.ndarray  # [N, L, D] observations / calibration.obs_scale (padding: 0)
    act: np.ndarray  # [N, L, A] actions, continuous columns / calibration.act_scale
    lengths: np.ndarray  # [N] int64
    is_success: np.ndarray  # [N] bool: a success (False: a failure's safe prefix)
    calibration: Calibration
    dir_cols: np.ndarray  # [C] int64 continuous action columns
    disc_cols: np.ndarray  # [Q] int64 discrete action columns
    span: np.ndarray  # [Q] range of each discrete column over the library
    config: MonitorConfig = MonitorConfig()
    threshold: float = math.inf  # alarm when S(t) > threshold (calibrate_threshold)
    threshold_info: dict = field(default_factory=dict, compare=False)
    dwell_scale: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [B] q_b (empty: no stall term)
    stall_threshold: float = math.inf  # ... or when d(t) > stall_threshold

    @property
    def initial(self) -> np.ndarray:
        return self.obs[:, 0]  # [N, D]

    @property
    def has_stall(self) -> bool:
        return self.dwell_scale.size > 0

    def without(self, k: int) -> Library:
        """The library less reference k (uncalibrated, no stall term): leave-one-out."""
        keep = np.arange(len(self.lengths)) != k
        return replace(self, obs=self.obs[keep], act=self.act[keep], lengths=self.lengths[keep],
                       is_success=self.is_success[keep], threshold=math.inf, threshold_info={},
                       dwell_scale=np.zeros(0), stall_threshold=math.inf)

    def raw(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference k's observations and actions in their own units (what `scale` undoes)."""
        n = int(self.lengths[k])
        a = self.act[k, :n].copy()
        a[:, self.dir_cols] *= self.calibration.act_scale[self.dir_cols]
        return self.obs[k, :n] * self.calibration.obs_scale, a

    def scale(self, obs: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw observations [T, D] and actions [T, A] in the library's units."""
        x = np.asarray(obs, np.float64) / self.calibration.obs_scale
        a = np.array(act, np.float64)
        a[..., self.dir_cols] /= self.calibration.act_scale[self.dir_cols]
        return x, a


def build_library(references: Sequence, is_success: Sequence[bool], dir_cols, disc_cols,
                  config: MonitorConfig = MonitorConfig()) -> Library:
    """references [(obs [T, D], act [T, A]), ...]; the successes (>= 2) calibrate the units (`auto.calibrate`)."""
    is_success = np.asarray(is_success, bool)
    if len(references) != len(is_success):
        raise ForkError(f"{len(references)} references but {len(is_success)} success flags")
    successes = [references[k] for k in np.flatnonzero(is_success)]
    dir_cols = np.asarray(dir_cols, np.int64)
    disc_cols = np.asarray(disc_cols, np.int64)
    calibration = calibrate(successes, dir_cols, disc_cols, config.detector)
    lengths = np.array([len(o) for o, _ in references], np.int64)
    if (lengths < 1).any():
        raise ForkError(f"reference {int(np.argmin(lengths))} is empty")
    dim, adim = references[0][0].shape[1], references[0][1].shape[1]
    obs = np.zeros((len(references), lengths.max(), dim))
    act = np.zeros((len(references), lengths.max(), adim))
    for k, (o, a) in enumerate(references):
        obs[k, :len(o)] = np.asarray(o, np.float64) / calibration.obs_scale
        act[k, :len(a)] = a
    act[..., dir_cols] /= calibration.act_scale[dir_cols]
    span = np.zeros(len(disc_cols))
    if len(disc_cols):
        stacked = np.concatenate([np.asarray(a, np.float64)[:, disc_cols] for _, a in references])
        span = stacked.max(0) - stacked.min(0)
    library = Library(obs, act, lengths, is_success, calibration, dir_cols, disc_cols, span, config)
    return replace(library, dwell_scale=dwell_scale(library)) if config.phase_bins else library


def dwell_scale(library: Library) -> np.ndarray:
    """q_b [B]: the `dwell_quantile` over the library's successes of each one's longest dwell in phase bin b, each
    followed through the library without itself; >= 1 step; a bin no success visits gets the largest q."""
    bins, q = library.config.phase_bins, library.config.dwell_quantile
    longest = [[] for _ in range(bins)]
    for k in np.flatnonzero(library.is_success):
        rest = library.without(k)
        if not rest.is_success.any():
            continue
        result = episode_scores(rest, *library.raw(k))
        b, dwell = result["phase_bin"], result["dwell"]
        for c in np.unique(b):
            longest[c].append(dwell[b == c].max())
    scale = np.array([max(float(np.quantile(v, q)), 1.0) if v else np.nan for v in longest])
    if np.isnan(scale).all():
        raise ForkError("no library success can be followed through the others (the stall term needs >= 2 "
                        "successes)")
    return np.where(np.isnan(scale), np.nanmax(scale), scale)


@numba.njit(cache=True)
def _step(obs, act, lengths, refs, offs, acc, x_t, a_t, t, unit, dir_cols, disc_cols, span, eps, tol, tol_disc,
          aligned):
    """One step for the followed references refs [K]: updates acc [K, L] (DTW rows) and aligned [K] in place;
    -> e(t) = min_k e_k(t)."""
    dim = obs.shape[2]
    best = np.inf
    for q in range(refs.shape[0]):
        k = refs[q]
        n = lengths[k]
        row = acc[q]
        # DTW row t from row t-1 (kept in `row`), right to left so that row[j-1], row[j-2] are still t-1's
        for j in range(n - 1, -1, -1):
            d = 0.0
            for c in range(dim):
                u = x_t[c] - obs[k, j, c]
                d += u * u
            if t == 0:
                row[j] = d if j == 0 else np.inf
            else:
                m = row[j]
                if j >= 1:
                    m = min(m, row[j - 1])
                if j >= 2:
                    m = min(m, row[j - 2])
                row[j] = d + m
        jstar = 0
        for j in range(1, n):
            if row[j] < row[jstar]:
                jstar = j
        aligned[q] = jstar
        comp = frame_components(obs[k, :n], act[k, :n], x_t, a_t, offs[q], jstar, jstar, dir_cols, disc_cols, span,
                                eps, tol, tol_disc)  # (direction, size, command, state)
        e = 0.0
        for c in range(4):
            if unit[c] > 0.0:
                e = max(e, comp[c] / unit[c])
        best = min(best, e)
    return best


@numba.njit(cache=True)
def _run(obs, act, lengths, refs, offs, acc, xs, as_, t0, s0, unit, dir_cols, disc_cols, span, eps, tol, tol_disc,
         cap, e_out, s_out, aligned_out):
    """Steps t0 .. t0 + len(xs) - 1 of one attempt (the compiled loop behind `episode_scores` and `Monitor`)."""
    s = s0
    aligned = np.zeros(refs.shape[0], np.int64)
    for i in range(xs.shape[0]):
        e = _step(obs, act, lengths, refs, offs, acc, xs[i], as_[i], t0 + i, unit, dir_cols, disc_cols, span, eps,
                  tol, tol_disc, aligned)
        s = max(0.0, s + min(e, cap) - 1.0)
        e_out[i] = e
        s_out[i] = s
        aligned_out[i] = aligned
    return s


class Monitor:
    """Streaming monitor over a library: `reset(obs0)`, then `step(obs, action)` once per control step, before the
    action is executed (obs: what the policy saw; action: what it is about to do), -> (score, alarm)."""

    def __init__(self, library: Library):
        self.library = library
        self.refs = np.zeros(0, np.int64)
        self.t = 0
        self.stall = 0.0

    def reset(self, obs0) -> None:
        lib = self.library
        x0 = np.asarray(obs0, np.float64) / lib.calibration.obs_scale  # [D]
        d = ((lib.initial - x0) ** 2).sum(1)  # [N]
        self.refs = np.argsort(d, kind="stable")[: lib.config.neighbours].astype(np.int64)  # [K]
        self.offs = x0[None] - lib.initial[self.refs]  # [K, D] where the attempt started apart from each
        self.acc = np.full((len(self.refs), lib.obs.shape[1]), np.inf)
        self.t, self.score, self.alarmed_at = 0, 0.0, None
        self.aligned = np.zeros(len(self.refs), np.int64)
        # the phase follows the successful references among those followed (all of them if none is one)
        ok = lib.is_success[self.refs]
        self.phase_refs = np.flatnonzero(ok) if ok.any() else np.arange(len(self.refs))
        self.phase_len = np.maximum(lib.lengths[self.refs[self.phase_refs]] - 1, 1)
        self.bin, self.dwell, self.stall = -1, 0, 0.0

    def step(self, obs, action) -> tuple[float, bool]:
        """-> (S(t), alarm: S(t) > threshold or, with the stall term, d(t) > stall_threshold); d(t) is
        `self.stall`."""
        if self.refs.size == 0:
            raise ForkError("Monitor.step before Monitor.reset")
        e, _, al = self._advance(np.asarray(obs)[None], np.asarray(action)[None])
        self.e, self.aligned = float(e[0]), al[0]
        alarm = self.score > self.library.threshold or self.stall > self.library.stall_threshold
        if alarm and self.alarmed_at is None:
            self.alarmed_at = self.t - 1
        return self.score, bool(alarm)

    def _phase(self, aligned: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stall term of steps with aligned frames [n, K] -> (phase bin [n], dwell [n], d [n]) (zeros without
        the stall term); carries the bin and dwell across calls."""
        lib, n = self.library, len(aligned)
        b, dwell, d = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        bins = lib.config.phase_bins
        if not bins:
            return b, dwell, d
        phase = np.median(aligned[:, self.phase_refs] / self.phase_len, axis=1)
        b[:] = np.minimum((phase * bins).astype(np.int64), bins - 1)
        for i in range(n):
            self.dwell = self.dwell + 1 if b[i] == self.bin else 0
            self.bin = b[i]
            dwell[i] = self.dwell
        if lib.has_stall:  # (a library being fitted has its phase but not yet its q_b)
            d[:] = dwell / lib.dwell_scale[b]
            self.stall = float(d[-1]) if n else self.stall
        return b, dwell, d

    def _advance(self, obs, act):
        """Steps self.t .. self.t + len(obs) - 1 (raw obs [n, D], act [n, A]) -> (e [n], S [n], aligned [n, K]);
        the stall term's (phase bin, dwell, d) of the same steps in self.last_phase."""
        lib, det = self.library, self.library.config.detector
        x, a = lib.scale(obs, act)
        n = len(x)
        e, s, al = np.zeros(n), np.zeros(n), np.zeros((n, len(self.refs)), np.int64)
        self.score = _run(lib.obs, lib.act, lib.lengths, self.refs, self.offs, self.acc, x, a, self.t, self.score,
                          lib.calibration.unit, lib.dir_cols, lib.disc_cols, lib.span, det.action_eps, det.tolerance,
                          det.discrete_tolerance, lib.config.step_cap, e, s, al)
        self.t += n
        self.last_phase = self._phase(al)
        return e, s, al


def episode_scores(library: Library, obs, act) -> dict:
    """A whole recorded attempt (obs [T, D], act [T, A]) at once: e [T], score [T] (S), aligned [T, K], refs [K],
    stall [T] (d; zeros without the stall term), phase_bin [T], dwell [T], alarm (first step with S > threshold
    or d > stall_threshold, or None): what `Monitor` gives step by step."""
    monitor = Monitor(library)
    monitor.reset(np.asarray(obs)[0])
    e, s, al = monitor._advance(np.asarray(obs), np.asarray(act))
    b, dwell, d = monitor.last_phase
    over = np.flatnonzero((s > library.threshold) | (d > library.stall_threshold))
    return {"e": e, "score": s, "aligned": al, "refs": monitor.refs, "stall": d, "phase_bin": b, "dwell": dwell,
            "alarm": int(over[0]) if over.size else None}


def conformal_threshold(maxima: np.ndarray, alpha: float) -> float:
    """The ceil((n + 1)(1 - alpha))-th smallest of n calibration maxima (split conformal); a ForkError when n is
    too small for alpha (that rank exceeds n)."""
    maxima = np.sort(np.asarray(maxima, np.float64))
    n = len(maxima)
    rank = math.ceil((n + 1) * (1.0 - alpha))
    if rank > n:
        raise ForkError(f"{n} calibration attempts cannot bound the false-alarm rate at alpha={alpha}: at least "
                        f"{math.ceil(1.0 / alpha) - 1} are needed")
    return float(maxima[rank - 1])


def calibrate_threshold(library: Library, successes: Sequence, alpha: float | None = None) -> Library:
    """The library with its alarm thresholds set from held-out successful attempts [(obs, act), ...] (never in the
    library): the conformal quantile of their max_t S(t) at `alpha` (default: the library config's), and with the
    stall term, of S and of d at alpha / 2 each."""
    alpha = library.config.alpha if alpha is None else alpha
    open_lib = replace(library, threshold=math.inf, stall_threshold=math.inf)
    results = [episode_scores(open_lib, o, a) for o, a in successes]
    info = {"calibration_maxima": [float(r["score"].max()) for r in results]}
    if library.has_stall:
        info["stall_calibration_maxima"] = [float(r["stall"].max()) for r in results]
    return with_alpha(replace(library, threshold_info=info), alpha)


def with_alpha(library: Library, alpha: float) -> Library:
    """The calibrated library with the thresholds for another false-alarm rate (same calibration attempts)."""
    maxima = np.asarray(library.threshold_info.get("calibration_maxima", ()), np.float64)
    if not maxima.size:
        raise ForkError("the library has no calibration attempts (calibrate_threshold first)")
    stall_maxima = np.asarray(library.threshold_info.get("stall_calibration_maxima", ()), np.float64)
    if library.has_stall and len(stall_maxima) != len(maxima):
        raise ForkError("the library's stall term was not calibrated (calibrate_threshold again)")
    per_term = alpha / 2 if library.has_stall else alpha
    threshold = conformal_threshold(maxima, per_term)
    stall_threshold = conformal_threshold(stall_maxima, per_term) if library.has_stall else math.inf
    alarmed = (maxima > threshold) | (stall_maxima > stall_threshold if library.has_stall else False)
    info = {"alpha": alpha, "calibration_attempts": len(maxima), "threshold": threshold,
            "calibration_alarm_rate": float(np.mean(alarmed)), "calibration_maxima": maxima.tolist()}
    if library.has_stall:
        info.update(alpha_per_term=per_term, stall_threshold=stall_threshold,
                    stall_calibration_maxima=stall_maxima.tolist())
    return replace(library, config=replace(library.config, alpha=alpha), threshold=threshold,
                   stall_threshold=stall_threshold, threshold_info=info)
