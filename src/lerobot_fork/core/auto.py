"""`auto`: a layout-free fork detector that calibrates itself on the dataset's successes (not in the paper;
docs/fork_accuracy.md, "auto").

Null: two successful attempts from nearby initial states show what "still on a successful path" looks like.
Each success is compared with its nearest other success (by where it starts: per column the median of its first
`start_frames` frames, so one bad first frame does not choose the partner) exactly as a failure is compared
with its success; the distribution of that divergence sets every unit the detector uses, so it holds no
constant in any dataset's units and no column index.

Per pair (failure f against its success s):
0. Project (`phase_bins` > 0, the `auto_latent` preset for frozen-encoder latents): every observation is first
   mapped onto the Fisher discriminant directions of the successes' time-normalized phase (each success frame's
   t / (T - 1) in `phase_bins` bins; scikit-learn's LDA with Ledoit-Wolf shrinkage), learned on the successes
   alone. Directions that move along the task and agree between successes at the same phase come first; the
   many directions of an image embedding that tell episodes apart (lighting, texture, where the can stands) or
   that are noise go. Steps 1-5 then run on the projection. Not for low-dimensional state, whose columns all
   carry behaviour (docs/fork_accuracy.md: development numbers both ways).
1. Scale: every observation and continuous action column is divided by its null unit, the `quantile` of its
   aligned success-vs-success difference (the null pairs are first aligned on the columns' spreads,
   `column_scales`), so a column in millimetres and the same column in metres give the same fork, and a column
   that is pure noise cannot outvote one that carries behaviour.
2. Align: unconstrained DTW of the failure's scaled observations to the success's (`align.dtw_ranges`): each
   failure frame i gets a range [lo(i), hi(i)] of success frames.
3. Divergence components at failure frame i, each the smallest over the success within `tolerance` frames of
   that range, its frames and, between each two of them, the point nearest the failure frame (timing
   differences and the sampling of the success are forgiven; a difference that persists is behaviour):
   - direction: |u_f(i) - u_s(j)| / 2 of the unit continuous actions, damped by m / (m + action_eps),
     m = min(|a_f(i)|, |a_s(j)|), so that near-zero actions (hovering, settling) do not disagree;
   - size: largest |a_f(i) - a_s(j)| over the continuous action columns (a change of speed keeps the direction);
   - command: largest |a_f(i) - a_s(j)| / span over the discrete action columns, within `discrete_tolerance`;
   - state: largest |o_f(i) - o_s(j)| over the observation columns, or that difference less the two attempts'
     offset at the start (`start_state`) where smaller (null pairs start apart; a failure that lines up beside the
     goal).
4. Normalize: each component is divided by its `quantile` over the null (the command component by at least
   half its span: successes may never disagree in a command); e(i) = the largest normalized component,
   smoothed over `smooth_width` frames. On the null, e > 1 happens on about (1 - quantile) of the frames.
5. Detect: one-sided CUSUM S_i = max(0, S_(i-1) + e_i - 1). The height is the (1 - `false_alarm`) quantile of
   max_i S_i over the null pairs: at most that fraction of success-vs-success comparisons would be called
   forked. The fork is the first frame of the first excursion that reaches the height; no alarm: the first
   frame of the highest excursion (fallback). An excursion restarts where e leaves the null again after the
   failure has been back inside it (e <= 1) for `rejoin` of the median success length: an earlier bump that
   returned is not the fork, even while S is still decaying from it.
6. Date: the excursion's start is where e first went over 1 (where the divergence is sure); the fork is dated
   earlier, to the start of its rising flank: back over the frames just before it while e is above the null's
   `flank` quantile of e (its upper quartile), where the failure had already left the successes' typical range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numba
import numpy as np

from lerobot_fork.core.action_onset import command_disagreement, command_spans
from lerobot_fork.core.align import dtw_ranges
from lerobot_fork.core.forks import (
    BatchForks,
    action_columns,
    batch_forks,
    empty_signals,
    pack_pairs,
    packed_inputs,
)
from lerobot_fork.core.knobs import Knobs
from lerobot_fork.core.score import smooth
from lerobot_fork.errors import ForkError

COMPONENTS = ("direction", "size", "command", "state")


@dataclass(frozen=True)
class AutoConfig(Knobs):
    quantile: float = 0.925  # null quantile that is one unit of each divergence component
    false_alarm: float = 0.2  # share of null (success vs success) comparisons the CUSUM height lets alarm
    action_eps: float = 0.25  # action norm (in column spreads) at which a direction disagreement counts half
    tolerance: int = 1  # success frames either side of the aligned range searched for the actions and state
    discrete_tolerance: int = 3  # ... and for the commands (an open/close a frame or two apart)
    smooth_width: int = 1  # centred moving average of e before the CUSUM
    min_prefix: int = 12  # a failure keeps max(min_prefix, tau_f) frames (clipped to its length)
    start_frames: int = 3  # an attempt's start (null partners, start offset): the median of its first frames
    rejoin: float = 0.05  # back inside the null (e <= 1) for this share of the median success length: rejoined
    phase_bins: int = 0  # > 0: observations projected onto the successes' phase discriminants (step 0); 0: as they are
    phase_frames: int = 20_000  # ... fitted on at most this many success frames (every k-th of each success)
    flank: float = 0.75  # a fork is dated back over the frames before its excursion with e above this null quantile

    def __post_init__(self):
        if not 0.5 <= self.quantile < 1.0 or not 0.0 < self.false_alarm < 1.0:
            raise ForkError(f"quantile in [0.5, 1) and false_alarm in (0, 1) required, got {self.quantile}, "
                            f"{self.false_alarm}")
        if self.action_eps < 0 or self.tolerance < 0 or self.discrete_tolerance < 0 or self.smooth_width < 1 \
                or self.min_prefix < 0 or self.start_frames < 1 or not 0.0 <= self.rejoin < 1.0:
            raise ForkError(f"action_eps, tolerances, min_prefix >= 0, smooth_width and start_frames >= 1, rejoin in "
                            f"[0, 1) required: {self}")
        if isinstance(self.phase_bins, bool) or int(self.phase_bins) != self.phase_bins or self.phase_bins == 1 \
                or self.phase_bins < 0:
            raise ForkError(f"phase_bins must be 0 (no projection) or an integer >= 2, got {self.phase_bins!r}",
                            key="phase_bins")
        if isinstance(self.phase_frames, bool) or int(self.phase_frames) != self.phase_frames or self.phase_frames < 2:
            raise ForkError(f"phase_frames must be an integer >= 2, got {self.phase_frames!r}", key="phase_frames")
        if not 0.0 <= self.flank < 1.0:
            raise ForkError(f"flank must be a null quantile in [0, 1) (0: no flank dating), got {self.flank!r}",
                            key="flank")

    detector = "auto"
    legacy = None  # hash = sha256 of every knob and the detector's name (knobs.py)
    # knobs added after the first hashes, at the value that reproduces the detector from before them (a hash drops
    # a knob there, so hashes recorded before it stay valid; a saved config without it loads with that value)
    added: ClassVar[dict] = {"phase_bins": 0, "phase_frames": 20_000, "flank": 0.0}
    align = "dtw"  # fixed: unconstrained DTW (reported beside the other detectors' alignment)
    min_length = 2  # shortest attempt the detector accepts


@dataclass(frozen=True)
class Calibration:
    """What the null taught: column spreads, component units and the CUSUM height."""

    obs_scale: np.ndarray  # [D] null unit of each observation column (its spread where the null never differs)
    act_scale: np.ndarray  # [A] ... of each action column (only the continuous ones are used)
    unit: np.ndarray  # [4] null quantile of each divergence component
    height: float  # CUSUM height
    null_pairs: int
    null_alarm_rate: float  # share of null pairs whose CUSUM reaches the height (<= false_alarm)
    rejoin_frames: int = 0  # frames inside the null after which a failure has rejoined the successes (0: never)
    flank_level: float = math.inf  # the null's `flank` quantile of e: a fork's rising flank is dated from there
    extra: dict = field(default_factory=dict, compare=False)
    projection: np.ndarray | None = field(default=None, compare=False)  # [D_raw, D] step 0's map (None: none)

    def as_report(self) -> dict:
        out = {"null_pairs": self.null_pairs, "null_alarm_rate": round(self.null_alarm_rate, 4),
               "height": round(float(self.height), 4), "rejoin_frames": self.rejoin_frames,
               **({"flank_level": round(float(self.flank_level), 4)} if math.isfinite(self.flank_level) else {}),
               "units": {c: round(float(u), 6) for c, u in zip(COMPONENTS, self.unit)}}
        if self.projection is not None:
            out["projection"] = list(self.projection.shape)
        return out

    def project(self, obs: np.ndarray) -> np.ndarray:
        """Observations [T, D_raw] -> what the detector compares [T, D] (step 0; unchanged without a projection)."""
        if self.projection is None:
            return obs
        if obs.shape[1] != self.projection.shape[0]:
            raise ForkError(f"observations have {obs.shape[1]} columns, the calibration's projection "
                            f"{self.projection.shape[0]}")
        return np.ascontiguousarray(obs @ self.projection)


def column_scales(frames: np.ndarray) -> np.ndarray:
    """[D] robust spread of each column over stacked frames [N, D]: the interquartile range / 1.349 (the std
    of a normal), the std where that is 0 (a column that is mostly constant), 1 for a constant column."""
    q1, q3 = np.percentile(frames, [25, 75], axis=0)
    s = (q3 - q1) / 1.349
    std = frames.std(axis=0)
    s = np.where(s > 1e-12 * (1 + np.abs(q1)), s, std)
    return np.where(s > 1e-12 * (1 + np.abs(q1)), s, 1.0)


@numba.njit(cache=True)
def start_state(x, k):
    """[D] where an attempt starts: per column the median of its first k frames (fewer where it is shorter), so that
    one bad first frame does not move it (robomimic's dataset_states_to_obs writes the observation that reset_to
    returns, whose object-to-eef half is stale)."""
    n = min(k, x.shape[0])
    out = np.empty(x.shape[1])
    for c in range(x.shape[1]):
        out[c] = np.median(x[:n, c])
    return out


@numba.njit(cache=True)
def segments(xs):
    """Each frame's segment to the next, dx [T, D] (0 at the last frame), and its squared length den [T]."""
    ts, dim = xs.shape
    dx, den = np.zeros((ts, dim)), np.zeros(ts)
    for j in range(ts - 1):
        s = 0.0
        for k in range(dim):
            dx[j, k] = xs[j + 1, k] - xs[j, k]
            s += dx[j, k] * dx[j, k]
        den[j] = s
    return dx, den


@numba.njit(cache=True)
def _segment_t(xf_i, xs_j, dx_j, den_j):
    """Fraction t in [0, 1] along the success segment xs_j -> xs_j + dx_j nearest to the failure frame (0 for a
    segment of length 0): the success between two of its frames, so that sampling does not look like divergence."""
    if den_j <= 0.0:
        return 0.0
    num = 0.0
    for k in range(xf_i.shape[0]):
        num += (xf_i[k] - xs_j[k]) * dx_j[k]
    return min(max(num / den_j, 0.0), 1.0)


@numba.njit(cache=True)
def success_tables(xs, as_, dir_cols):
    """What `window_components` reads of each success frame, computed once per success: its continuous actions
    gathered (cs [T, C]), their norms (ns [T]) and unit vectors (us [T, C]), its `segments` (dx, den)."""
    ts, nc = xs.shape[0], dir_cols.shape[0]
    cs, us, ns = np.empty((ts, nc)), np.zeros((ts, nc)), np.zeros(ts)
    for j in range(ts):
        s = 0.0
        for q in range(nc):
            cs[j, q] = as_[j, dir_cols[q]]
            s += cs[j, q] ** 2
        ns[j] = math.sqrt(s)
        if ns[j] > 0.0:
            for q in range(nc):
                us[j, q] = cs[j, q] / ns[j]
    dx, den = segments(xs)
    return cs, us, ns, dx, den


@numba.njit(cache=True)
def _direction(uf, nf, u, n, eps):
    """Damped half distance of two unit action vectors (norms nf, n): 0 when either action is zero."""
    m = min(nf, n)
    if m <= 0.0:
        return 0.0
    s = 0.0
    for q in range(uf.shape[0]):
        d = uf[q] - u[q]
        s += d * d
    return 0.5 * math.sqrt(s) * m / (m + eps)


@numba.njit(cache=True)
def _state_within(xf_i, xs_j, dx_j, t, off, bound):
    """max over columns of min(|u|, |u - off|), u = failure frame - (success frame + t segment), stopping once it
    reaches `bound` (the caller keeps the smallest over points, so the rest cannot lower it)."""
    st = 0.0
    for k in range(xf_i.shape[0]):
        u = xf_i[k] - (xs_j[k] + t * dx_j[k]) if t > 0.0 else xf_i[k] - xs_j[k]
        st = max(st, min(abs(u), abs(u - off[k])))
        if st >= bound:
            break
    return st


@numba.njit(cache=True)
def window_components(xf_i, cf, uf, nf, xs, cs, us, ns, dx, den, off, j0, j1, eps, ca, ua):
    """(direction, size, state) of one failure frame (observation xf_i [D]; continuous action cf [C], its unit
    vector uf and norm nf) against success frames j0..j1 (tables from `success_tables`) and, between each two, the
    point of the segment nearest the failure frame (module doc, step 3); ca, ua [C]: scratch."""
    nc = cf.shape[0]
    best_dir, best_size, best_state = np.inf, np.inf, np.inf
    for j in range(j0, j1 + 1):
        best_dir = min(best_dir, _direction(uf, nf, us[j], ns[j], eps))
        size = 0.0
        for q in range(nc):
            size = max(size, abs(cf[q] - cs[j, q]))
        best_size = min(best_size, size)
        best_state = min(best_state, _state_within(xf_i, xs[j], dx[j], 0.0, off, best_state))
        t = _segment_t(xf_i, xs[j], dx[j], den[j]) if j < j1 else 0.0
        if t <= 0.0:
            continue
        s = 0.0
        for q in range(nc):
            ca[q] = cs[j, q] + t * (cs[j + 1, q] - cs[j, q])
            s += ca[q] ** 2
        n = math.sqrt(s)
        for q in range(nc):
            ua[q] = ca[q] / n if n > 0.0 else 0.0
        best_dir = min(best_dir, _direction(uf, nf, ua, n, eps))
        size = 0.0
        for q in range(nc):
            size = max(size, abs(cf[q] - ca[q]))
        best_size = min(best_size, size)
        best_state = min(best_state, _state_within(xf_i, xs[j], dx[j], t, off, best_state))
    return best_dir, best_size, best_state


@numba.njit(cache=True)
def _failure_action(af_i, dir_cols, cf, uf):
    """Gather the failure frame's continuous action into cf, its unit vector into uf; -> its norm."""
    s = 0.0
    for q in range(dir_cols.shape[0]):
        cf[q] = af_i[dir_cols[q]]
        s += cf[q] ** 2
    nf = math.sqrt(s)
    for q in range(dir_cols.shape[0]):
        uf[q] = cf[q] / nf if nf > 0.0 else 0.0
    return nf


@numba.njit(cache=True)
def frame_components(xs, as_, xf_i, af_i, off, lo_i, hi_i, dir_cols, disc_cols, span, eps, tol, tol_disc):
    """(direction, size, command, state) of one failure frame (xf_i [D], af_i [A]) against the success frames
    within tol of its aligned range [lo_i, hi_i] (module doc, step 3): the streaming monitor's call, with the
    success's tables made for the window only."""
    nc = dir_cols.shape[0]
    j0, j1 = max(lo_i - tol, 0), min(hi_i + tol, xs.shape[0] - 1)
    cs, us, ns, dx, den = success_tables(xs[j0:j1 + 1], as_[j0:j1 + 1], dir_cols)
    cf, uf, ca, ua = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    nf = _failure_action(af_i, dir_cols, cf, uf)
    d, size, st = window_components(xf_i, cf, uf, nf, xs[j0:j1 + 1], cs, us, ns, dx, den, off, 0, j1 - j0, eps,
                                    ca, ua)
    disc = command_disagreement(af_i, as_, lo_i - tol_disc, hi_i + tol_disc, disc_cols, span)
    return d, size, disc, st  # without continuous columns, direction and size are 0


@numba.njit(cache=True)
def components(xs, xf, as_, af_, lo, hi, dir_cols, disc_cols, eps, tol, tol_disc, start):
    """[Tf, 4] divergence components of failure frames (module doc, step 3). xs [Ts, D], xf [Tf, D]: scaled
    observations; as_ [Ts, A], af_ [Tf, A]: actions, continuous columns scaled."""
    tf, ts, nc = xf.shape[0], xs.shape[0], dir_cols.shape[0]
    span = command_spans(af_, as_, disc_cols)
    off = start_state(xf, start) - start_state(xs, start)  # where the two attempts started apart
    cs, us, ns, dx, den = success_tables(xs, as_, dir_cols)
    cf, uf, ca, ua = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    out = np.zeros((tf, 4))
    for i in range(tf):
        nf = _failure_action(af_[i], dir_cols, cf, uf)
        d, size, st = window_components(xf[i], cf, uf, nf, xs, cs, us, ns, dx, den, off, max(lo[i] - tol, 0),
                                        min(hi[i] + tol, ts - 1), eps, ca, ua)
        out[i, 0], out[i, 1] = d, size  # 0 without continuous columns
        out[i, 2] = command_disagreement(af_[i], as_, lo[i] - tol_disc, hi[i] + tol_disc, disc_cols, span)
        out[i, 3] = st
    return out


@numba.njit(cache=True)
def column_differences(xs, xf, a_s, a_f, lo, hi, tol, start):
    """[Tf, D + A] per column, the smallest |difference| over the success frames within tol of the aligned
    range and the points between them nearest the failure frame (observations: also allowing for the start
    offset, as `components`). xs, xf: observations scaled for the projection; the differences are in their
    units."""
    tf, ts, dim, adim = xf.shape[0], xs.shape[0], xs.shape[1], a_s.shape[1]
    off = start_state(xf, start) - start_state(xs, start)
    dx, den = segments(xs)
    out = np.full((tf, dim + adim), np.inf)
    for i in range(tf):
        j0, j1 = max(lo[i] - tol, 0), min(hi[i] + tol, ts - 1)
        for j in range(j0, j1 + 1):
            t_near = _segment_t(xf[i], xs[j], dx[j], den[j]) if j < j1 else 0.0
            jn = min(j + 1, ts - 1)
            for t in (0.0, t_near):
                for k in range(dim):
                    u = xf[i, k] - (xs[j, k] + t * dx[j, k])
                    out[i, k] = min(out[i, k], min(abs(u), abs(u - off[k])))
                for k in range(adim):
                    out[i, dim + k] = min(out[i, dim + k], abs(a_f[i, k] - (a_s[j, k] + t * (a_s[jn, k] - a_s[j, k]))))
    return out


@numba.njit(cache=True)
def divergence(comp, unit, width):
    """[T] e = smoothed max over components of comp / unit (a zero unit leaves its component out)."""
    e = np.zeros(comp.shape[0])
    for i in range(comp.shape[0]):
        for c in range(comp.shape[1]):
            if unit[c] > 0.0:
                e[i] = max(e[i], comp[i, c] / unit[c])
    return smooth(e, width) if width > 1 else e


@numba.njit(cache=True)
def cusum_max(e):
    s = 0.0
    best = 0.0
    for i in range(e.shape[0]):
        s = max(0.0, s + e[i] - 1.0)
        best = max(best, s)
    return best


@numba.njit(cache=True)
def flank_start(e, start, level):
    """The first frame of the run of frames with e > level that ends just before `start` (start itself where the
    frame before it is at or under level): the rising flank of the excursion that starts there (module doc, 6)."""
    while start > 0 and e[start - 1] > level:
        start -= 1
    return start


@numba.njit(cache=True)
def cusum_alarm(e, height, rejoin=0, flank_level=np.inf):
    """-> (first frame of the first excursion of S = max(0, S + e - 1) above height, False); without an alarm,
    (first frame of the excursion that got highest, True): the likeliest fork of a failure that never left the
    successes' range for long (a single frame with the largest e when S never left 0). An excursion restarts
    where e leaves the null again after `rejoin` (> 0) frames inside it (e <= 1): the failure had rejoined the
    successes, and S had not yet decayed from an earlier bump. Either frame is then moved back over its rising
    flank, the frames just before it with e > flank_level (inf: not moved)."""
    s = 0.0
    start = 0
    inside = 0  # frames in a row with e <= 1
    best, best_start = 0.0, int(np.argmax(e))
    for i in range(e.shape[0]):
        if s == 0.0 or (0 < rejoin <= inside and e[i] > 1.0):
            start = i
        inside = inside + 1 if e[i] <= 1.0 else 0
        s = max(0.0, s + e[i] - 1.0)
        if s > height:
            return flank_start(e, start, flank_level), False
        if s > best:
            best, best_start = s, start
    return flank_start(e, best_start, flank_level), True


@numba.njit(cache=True)
def pair_components(os_, as_, of_, af_, obs_scale, act_scale, dir_cols, disc_cols, eps, tol, tol_disc, start):
    """Scale, align, and compute the components of one pair -> (comp [Tf, 4], lo [Tf], hi [Tf])."""
    xs = os_ / obs_scale
    xf = of_ / obs_scale
    a_s = as_.copy()
    a_f = af_.copy()
    for c in dir_cols:
        a_s[:, c] /= act_scale[c]
        a_f[:, c] /= act_scale[c]
    lo, hi = dtw_ranges(xf, xs)
    return components(xs, xf, a_s, a_f, lo, hi, dir_cols, disc_cols, eps, tol, tol_disc, start), lo, hi


def phase_labels(length: int, bins: int) -> np.ndarray:
    """[T] the phase bin of each frame of an attempt of `length` frames: t / (T - 1) in `bins` equal bins."""
    return np.minimum((np.arange(length) / max(length - 1, 1) * bins).astype(np.int64), bins - 1)


def phase_projection(obs: Sequence[np.ndarray], bins: int, max_frames: int = 20_000) -> np.ndarray:
    """[D, m] the linear map of observations onto the Fisher discriminant directions of the successes' phase bins
    (module doc, step 0), best first; m = min(bins present - 1, D). scikit-learn's LinearDiscriminantAnalysis
    (eigen solver, Ledoit-Wolf shrinkage, so D may exceed what the frames could estimate alone), fitted on every
    k-th frame of each success, k the smallest stride that keeps at most `max_frames` (memory: a few copies of
    the frames fitted on; 600 successes of 150 frames x 1024 took 3.8 GB peak and 16 s in full, 1.5 GB with the
    0.74 GB input and 4 s at 20,000 frames)."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    stride = max(1, math.ceil(sum(len(o) for o in obs) / max_frames))
    x = np.concatenate([o[::stride] for o in obs])
    y = np.concatenate([phase_labels(len(o), bins)[::stride] for o in obs])
    if len(np.unique(y)) < 2:
        raise ForkError(f"the phase projection needs successes of at least 2 frames, got lengths "
                        f"{sorted({len(o) for o in obs})}")
    if not np.any(x.std(axis=0) > 0):
        raise ForkError("the phase projection needs an observation column that varies; every column is constant")
    lda = LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto").fit(x, y)
    d = x.shape[1]
    return lda.transform(np.eye(d)) - lda.transform(np.zeros((1, d)))  # linear part of its (affine) transform


def _null_partners(initial: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """[S] index of each success's nearest other success by scaled initial state."""
    x = initial / scale
    d = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    return np.argmin(d, axis=1)


def calibrate(successes, dir_cols, disc_cols, config: AutoConfig = AutoConfig()) -> Calibration:
    """Null from successes [(obs [T, D], act [T, A]), ...] (at least 2): each against its nearest other one."""
    if len(successes) < 2:
        raise ForkError(f"the auto detector calibrates on at least 2 successful episodes, got {len(successes)} "
                        "(choose another preset, e.g. --preset paper, for a single pair)")
    dir_cols = np.asarray(dir_cols, np.int64)
    disc_cols = np.asarray(disc_cols, np.int64)
    obs = [np.ascontiguousarray(o, np.float64) for o, _ in successes]
    act = [np.ascontiguousarray(a, np.float64) for _, a in successes]
    projection = phase_projection(obs, config.phase_bins, config.phase_frames) if config.phase_bins else None
    if projection is not None:
        obs = [np.ascontiguousarray(o @ projection) for o in obs]
    spread_o = column_scales(np.concatenate(obs))
    spread_a = column_scales(np.concatenate(act))
    partner = _null_partners(np.stack([start_state(o, config.start_frames) for o in obs]), spread_o)
    # pass 1: align by column spreads; each column's unit = the null quantile of its aligned difference
    diffs = []
    for k in range(len(obs)):
        xs, xf = obs[partner[k]] / spread_o, obs[k] / spread_o
        lo, hi = dtw_ranges(xf, xs)
        diffs.append(column_differences(xs, xf, act[partner[k]], act[k], lo, hi, config.tolerance,
                                         config.start_frames))
    col_unit = np.quantile(np.concatenate(diffs), config.quantile, axis=0)
    col_unit[:obs[0].shape[1]] *= spread_o  # back to the columns' own units
    dim = obs[0].shape[1]
    obs_scale = np.where(col_unit[:dim] > 0, col_unit[:dim], spread_o)
    act_scale = np.where(col_unit[dim:] > 0, col_unit[dim:], spread_a)
    comps = [pair_components(obs[partner[k]], act[partner[k]], obs[k], act[k], obs_scale, act_scale, dir_cols,
                             disc_cols, config.action_eps, config.tolerance, config.discrete_tolerance,
                             config.start_frames)[0]
             for k in range(len(obs))]
    allc = np.concatenate(comps)
    unit = np.maximum(np.quantile(allc, config.quantile, axis=0), 1e-9)  # identical successes: any difference counts
    unit[2] = max(unit[2], 0.5) if len(disc_cols) else 0.0  # a zero unit leaves its component out
    if len(dir_cols) == 0:
        unit[0] = unit[1] = 0.0
    null_e = [divergence(c, unit, config.smooth_width) for c in comps]
    maxima = np.array([cusum_max(e) for e in null_e])
    height = max(float(np.quantile(maxima, 1.0 - config.false_alarm, method="higher")), 1.0)
    rejoin = max(1, round(config.rejoin * float(np.median([len(o) for o in obs])))) if config.rejoin > 0 else 0
    flank_level = float(np.quantile(np.concatenate(null_e), config.flank)) if config.flank > 0 else math.inf
    return Calibration(obs_scale, act_scale, unit, height, len(obs), float(np.mean(maxima > height)), rejoin,
                       flank_level, {"partners": partner}, projection)


def detect(os_, as_, of_, af_, calibration: Calibration, dir_cols, disc_cols, config: AutoConfig = AutoConfig(),
           with_state: bool = False):
    """One pair -> (tau_f, fallback, e [Tf], lo [Tf], hi [Tf]) (+ the normalized state component [Tf])."""
    os_ = calibration.project(np.ascontiguousarray(os_, np.float64))
    of_ = calibration.project(np.ascontiguousarray(of_, np.float64))
    comp, lo, hi = pair_components(os_, np.ascontiguousarray(as_, np.float64),
                                   of_, np.ascontiguousarray(af_, np.float64),
                                   calibration.obs_scale, calibration.act_scale, np.asarray(dir_cols, np.int64),
                                   np.asarray(disc_cols, np.int64), config.action_eps, config.tolerance,
                                   config.discrete_tolerance, config.start_frames)
    e = divergence(comp, calibration.unit, config.smooth_width)
    tau_f, fallback = cusum_alarm(e, calibration.height, calibration.rejoin_frames, calibration.flank_level)
    if with_state:
        return int(tau_f), bool(fallback), e, lo, hi, comp[:, 3] / calibration.unit[3]
    return int(tau_f), bool(fallback), e, lo, hi


@numba.njit(cache=True)
def _mine_batch(obs_s, act_s, obs_f, act_f, off_s, off_f, obs_scale, act_scale, unit, height, rejoin, flank_level,
                dir_cols, disc_cols, eps, tol, tol_disc, start, width, jmap_out, d_o_out, e_out, cand_out, tau_s,
                tau_f, fallback):
    """Every packed pair in one compiled loop (`mine_auto`): the success-axis signals and the fork of each."""
    for k in range(off_s.shape[0] - 1):
        a, b, c, d = off_s[k], off_s[k + 1], off_f[k], off_f[k + 1]
        comp, lo, hi = pair_components(obs_s[a:b], act_s[a:b], obs_f[c:d], act_f[c:d], obs_scale, act_scale,
                                       dir_cols, disc_cols, eps, tol, tol_disc, start)
        e = divergence(comp, unit, width)
        t, fb = cusum_alarm(e, height, rejoin, flank_level)
        jmap = jmap_out[a:b]
        jmap[:] = -1
        for i in range(d - c - 1, -1, -1):  # the first failure frame matched to each success frame
            for j in range(lo[i], hi[i] + 1):
                jmap[j] = i
        last = 0
        for j in range(b - a):
            jmap[j] = max(jmap[j], 0)
            last = max(last, jmap[j])
            jmap[j] = last
            e_out[a + j] = e[last]
            d_o_out[a + j] = comp[last, 3] / unit[3]
            cand_out[a + j] = e[last] > 1.0
        tau_s[k], tau_f[k], fallback[k] = lo[t], t, fb


def mine_auto(pairs: Sequence, config: AutoConfig = AutoConfig(), pair_ids: Sequence | None = None, *,
              continuous_actions: Sequence[int] | None = None, discrete_actions: Sequence[int] = (),
              successes: Sequence | None = None, calibration: Calibration | None = None) -> BatchForks:
    """The auto detector on every pair, reported on the success axis like the miner: jmap[j] = the first failure
    frame matched to success frame j, score[j] = d_a[j] = e(jmap[j]), d_o[j] = the state component there,
    d_+ = 0, candidates = e > 1; tau_f is the detected failure frame and tau_s = lo(tau_f).

    continuous_actions / discrete_actions: the action columns' roles (None: every column not discrete is
    continuous); the null is `successes` [(obs, act), ...] (None: the successes of the pairs), unless a
    `calibration` is given."""
    packed, ts, tf, off, off_f, pair_ids = packed_inputs(*pack_pairs(pairs, pair_ids, config.min_length),
                                                         config.min_length, checked=True)
    cont, disc = action_columns(continuous_actions, discrete_actions, packed[1].shape[1])
    if calibration is None:
        if successes is None:  # the pairs' successes, each once (a success may serve several pairs)
            firsts = {}
            for k in range(len(ts)):
                firsts.setdefault(id(pairs[k][0]), (packed[0][off[k]:off[k + 1]], packed[1][off[k]:off[k + 1]]))
            successes = list(firsts.values())
        calibration = calibrate(successes, cont, disc, config)
    if calibration.projection is not None:
        packed = (calibration.project(packed[0]), packed[1], calibration.project(packed[2]), *packed[3:])
    flat = empty_signals(int(off[-1]))
    tau_s, tau_f = np.zeros(len(ts), np.int64), np.zeros(len(ts), np.int64)
    fallback = np.zeros(len(ts), np.bool_)
    _mine_batch(*packed, off, off_f, calibration.obs_scale, calibration.act_scale, calibration.unit,
                float(calibration.height), int(calibration.rejoin_frames), float(calibration.flank_level), cont, disc,
                float(config.action_eps), int(config.tolerance), int(config.discrete_tolerance),
                int(config.start_frames), int(config.smooth_width), flat["jmap"], flat["d_o"], flat["d_a"],
                flat["candidates"], tau_s, tau_f, fallback)
    flat["score_raw"][:] = flat["score"][:] = flat["d_a"]
    return batch_forks(pair_ids, config, ts, tf, off, flat, ts.copy(), tau_s, tau_f, fallback, calibration)
