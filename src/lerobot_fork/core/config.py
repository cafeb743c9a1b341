"""Every knob of the fork miner, with the paper's defaults (Sec. III-C, Appendix B), the named presets
of the paper's Tables XI and XIII, and the divergence-onset presets of docs/fork_accuracy.md."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

from lerobot_fork.errors import ForkError

ALIGNMENTS = ("time", "dtw")
SELECTIONS = ("earliest", "argmax_candidate", "argmax", "onset", "action_onset")
DTW_STEPS = ("slope2", "symmetric")
ONSET_DETECTORS = ("run", "cusum")


@dataclass(frozen=True)
class MinerConfig:
    chunk: int = 8  # H: action-chunk length of d_a (frames i .. i+H-1)
    future: int = 12  # Delta: future offset of d_+
    smooth_width: int = 5  # centred moving average of the score; 1 = no smoothing
    min_prefix: int = 12  # a failure keeps max(min_prefix, tau_f) frames (clipped to its length)
    score_quantile: float | None = 0.8  # candidates in the top score quintile; None = gate off
    state_quantile: float | None = 0.6  # candidates with d_o <= this quantile of d_o; None = gate off
    future_quantile: float | None = 0.7  # candidates with d_+ >= this quantile of d_+; None = gate off
    selection: str = "earliest"  # earliest candidate | argmax_candidate (best candidate) | argmax (ignore gates)
    align: str = "time"  # time: j(i) = round(i (Tf-1)/(Ts-1)); dtw: banded DTW on z-scored observations
    dtw_radius: int = 25  # Sakoe-Chiba radius, around the normalized-time diagonal
    dtw_step: str = "symmetric"  # symmetric: steps (1,1) (1,0) (0,1); slope2: (1,1) (1,2) (2,1) (align.py)
    use_action: bool = True  # score factor d_a
    use_state: bool = True  # score factor exp(-d_o / sigma_o) (the "current-state gate")
    use_future: bool = True  # score factor sigmoid((d_+ - m_+) / mad_+)
    # Not in the paper (docs/fork_accuracy.md). Left at their defaults they change nothing, not even hash().
    obs_dims: tuple[int, ...] | None = None  # observation columns the miner reads (alignment and signals); None = all
    onset_threshold: float = 1.5  # selection "onset": divergence level (z-units of the pair) that counts as diverged
    onset_run: int = 3  # selection "onset": ... once it stays above onset_threshold for this many aligned frames
    # selection "action_onset" (core/action_onset.py) also reads onset_threshold and onset_run, and:
    action_dims: tuple[int, ...] | None = None  # action columns compared by direction; None = all not discrete
    discrete_action_dims: tuple[int, ...] = ()  # action columns compared as commands (e.g. the gripper)
    action_eps: float = 0.2  # action norm at which a direction disagreement counts half
    action_tolerance: int = 1  # success frames either side of the aligned range searched for the direction
    discrete_tolerance: int = 3  # ... and for the commands
    onset_floor: float = 0.1  # walk the onset back while the divergence stays above this
    action_raw_scale: float = 0.0  # > 0: also |a_f - a_s| over action_dims / this (magnitude, not only direction)
    relative_dims: tuple[int, ...] = ()  # observation columns (e.g. object relative to the gripper) also compared
    relative_scale: float = 0.3  # ... as |o_f - o_s| in their own units / this, at the aligned success frames
    onset_detector: str = "run"  # run: onset_threshold for onset_run frames | cusum: cusum_reference/height
    cusum_reference: float = 0.12  # divergence that a CUSUM forgives per frame
    cusum_height: float = 1.6  # accumulated divergence above the reference that counts as a fork

    def __post_init__(self):
        if self.chunk < 1 or self.future < 0 or self.smooth_width < 1 or self.min_prefix < 0:
            raise ForkError(f"chunk >= 1, future >= 0, smooth_width >= 1, min_prefix >= 0 required: {self}")
        for name in ("score_quantile", "state_quantile", "future_quantile"):
            q = getattr(self, name)
            if q is not None and not 0.0 <= q <= 1.0:
                raise ForkError(f"{name} must be in [0, 1] or None, got {q}")
        if self.align not in ALIGNMENTS:
            raise ForkError(f"align must be one of {ALIGNMENTS}, got {self.align!r}")
        if self.selection not in SELECTIONS:
            raise ForkError(f"selection must be one of {SELECTIONS}, got {self.selection!r}")
        if self.dtw_step not in DTW_STEPS:
            raise ForkError(f"dtw_step must be one of {DTW_STEPS}, got {self.dtw_step!r}")
        if self.dtw_radius < 0:
            raise ForkError(f"dtw_radius must be >= 0, got {self.dtw_radius}")
        if not (self.use_action or self.use_state or self.use_future):
            raise ForkError("at least one score term (use_action, use_state, use_future) must be on")
        for name, may_be_empty in (("obs_dims", False), ("action_dims", True), ("discrete_action_dims", True),
                                   ("relative_dims", True)):
            dims = getattr(self, name)
            if dims is None:
                continue
            dims = tuple(dims)
            if (not dims and not may_be_empty) or len(set(dims)) != len(dims) or \
                    any(int(d) != d or d < 0 for d in dims):
                raise ForkError(f"{name} must be distinct non-negative column indices or None, got {getattr(self, name)}")
            object.__setattr__(self, name, tuple(int(d) for d in dims))  # a list from a CLI becomes hashable
        if self.action_dims is not None and set(self.action_dims) & set(self.discrete_action_dims):
            raise ForkError(f"a column cannot be both direction-compared and discrete: {self.action_dims} "
                            f"and {self.discrete_action_dims}")
        if self.action_eps < 0 or self.action_tolerance < 0 or self.discrete_tolerance < 0:
            raise ForkError(f"action_eps, action_tolerance and discrete_tolerance must be >= 0, got "
                            f"{self.action_eps}, {self.action_tolerance}, {self.discrete_tolerance}")
        if self.onset_detector not in ONSET_DETECTORS:
            raise ForkError(f"onset_detector must be one of {ONSET_DETECTORS}, got {self.onset_detector!r}")
        if self.action_raw_scale < 0 or self.cusum_reference < 0 or not self.cusum_height > 0 or \
                not self.relative_scale > 0:
            raise ForkError(f"action_raw_scale >= 0, cusum_reference >= 0, cusum_height > 0 and relative_scale > 0 "
                            f"required, got {self.action_raw_scale}, {self.cusum_reference}, {self.cusum_height}, "
                            f"{self.relative_scale}")
        if not self.onset_threshold > 0 or self.onset_run < 1:
            raise ForkError(f"onset_threshold > 0 and onset_run >= 1 required, got {self.onset_threshold}, "
                            f"{self.onset_run}")

    @property
    def min_length(self) -> int:
        """Shortest attempt the miner accepts: one full action chunk plus the future offset."""
        return self.chunk + self.future

    def replace(self, **changes) -> MinerConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def hash(self) -> str:
        """Stable short hash of every knob, recorded beside curated data. Knobs added after the paper's set
        (`_LATER_KNOBS`) enter only when they differ from their defaults, so older hashes stay valid."""
        d = self.to_dict()
        for name, default in _LATER_KNOBS.items():
            if d[name] == default:
                del d[name]
        blob = json.dumps(d, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


_LATER_KNOBS = {"obs_dims": None, "onset_threshold": 1.5, "onset_run": 3, "action_dims": None,
                "discrete_action_dims": (), "action_eps": 0.2, "action_tolerance": 1, "discrete_tolerance": 3,
                "onset_floor": 0.1, "action_raw_scale": 0.0, "onset_detector": "run", "cusum_reference": 0.12,
                "cusum_height": 1.6, "relative_dims": (), "relative_scale": 0.3}


@dataclass(frozen=True)
class Preset:
    """A named detector setting: its config (MinerConfig: the paper's miner and the onset rules; AutoConfig: the
    auto detector) and what it does."""

    config: object
    doc: str = field(default="", compare=False)

    @property
    def detector(self) -> str:
        return getattr(self.config, "detector", "miner")


_PAPER = MinerConfig()

# Table XI (selection-rule sensitivity) and Table XIII (score-term ablations). Choices where the paper
# leaves a variant open are written in each doc string. Ablations change only the score terms; the gates
# stay as in the default rule unless the variant's name says otherwise.
PRESETS: dict[str, Preset] = {
    "paper": Preset(_PAPER, "The paper's default rule (Sec. III-C), time alignment."),
    "paper_dtw": Preset(_PAPER.replace(align="dtw"), "The default rule with banded-DTW progress alignment."),
    "argmax_gate": Preset(
        _PAPER.replace(selection="argmax_candidate"),
        "Best-scoring candidate instead of the earliest one (Table XI 'argmax_gate').",
    ),
    "full_no_gates": Preset(
        _PAPER.replace(state_quantile=None, future_quantile=None),
        "Full score; the d_o and d_+ gates are off, the top-quintile gate and earliest rule stay (Table XI).",
    ),
    "future6": Preset(_PAPER.replace(future=6), "Future offset Delta = 6 (Table XI)."),
    "future24": Preset(_PAPER.replace(future=24), "Future offset Delta = 24 (Table XI)."),
    "loose_gates": Preset(
        _PAPER.replace(score_quantile=0.7, state_quantile=0.7, future_quantile=0.6),
        "Looser gates: top 30 % score, d_o <= p70, d_+ >= p60 (the paper gives no values; our choice).",
    ),
    "smooth1": Preset(_PAPER.replace(smooth_width=1), "No score smoothing (Table XI)."),
    "state_future": Preset(
        _PAPER.replace(use_action=False),
        "Score = exp(-d_o/sigma_o) * sigmoid(d_+); no action term (Table XI 'state_future'; the same score "
        "as Table XIII 'current-state gate + future').",
    ),
    "action_only": Preset(
        _PAPER.replace(use_state=False, use_future=False), "Score = d_a (Table XIII 'Action only')."
    ),
    "action_future": Preset(_PAPER.replace(use_state=False), "Score = d_a * sigmoid(d_+) (Table XIII)."),
    "state_gate_future": Preset(
        _PAPER.replace(use_action=False),
        "Score = exp(-d_o/sigma_o) * sigmoid(d_+) (Table XIII 'Current-state gate + future'); the paper's "
        "'gate' is the soft factor exp(-d_o/sigma_o), so this equals state_future.",
    ),
    "action_state_gate": Preset(
        _PAPER.replace(use_future=False), "Score = d_a * exp(-d_o/sigma_o) (Table XIII)."
    ),
    "future_only": Preset(
        _PAPER.replace(use_action=False, use_state=False),
        "Score = sigmoid((d_+ - m_+)/mad_+), monotone in d_+ (Table XIII 'Future state only').",
    ),
}


# Divergence onset (docs/fork_accuracy.md): align by DTW, then walk back from the first frame where the
# z-scored state distance stays above onset_threshold to where it last stopped rising. chunk = 1 and
# future = 0 let the valid range cover every aligned frame (a failure that ends 13 frames after its fork
# keeps its fork inside it); d_a and d_+ are still computed for reports but do not select.
_ONSET = _PAPER.replace(selection="onset", align="dtw", chunk=1, future=0, smooth_width=1)

# Columns of the 23-D low-dim Can state as `lerobot-fork convert robomimic` writes it (observation.state =
# eef_pos 0-2, eef_quat 3-6, gripper_qpos 7-8; observation.environment_state = robosuite 1.5 `object`:
# can-to-eef pos 9-11, can-to-eef quat 12-15, can pos 16-18, can quat 19-22): positions and finger opening,
# no quaternions (the can-to-eef quaternion flips sign between q and -q from one frame to the next).
CAN_LOWDIM_POSITION_DIMS = (0, 1, 2, 7, 8, 9, 10, 11, 16, 17, 18)

PRESETS.update({
    "onset": Preset(
        _ONSET,
        "Divergence onset on every observation column: DTW alignment (z-scored observations, radius 25); "
        "divergence = z-scored aligned state distance; fork = the last frame where it was still rising before "
        "it first stays above 1.5 for 3 frames. Not in the paper.",
    ),
    "onset_can": Preset(
        _ONSET.replace(obs_dims=CAN_LOWDIM_POSITION_DIMS),
        "onset on the Can low-dim positions and finger opening only (CAN_LOWDIM_POSITION_DIMS: quaternions "
        "dropped). Needs the 23-D Can state layout. Not in the paper.",
    ),
})

# Action onset (core/action_onset.py, docs/fork_accuracy.md): the first failure frame whose action the success
# never took at the DTW-aligned state and that keeps disagreeing. Threshold 0.2, run 3, floor 0.1 and the
# tolerances 1 / 3 were chosen on the even pair ids of the 100-pair mixed-mode file (odd ids held out).
_ACTION_ONSET = _PAPER.replace(selection="action_onset", align="dtw", chunk=1, future=0, smooth_width=1,
                               onset_threshold=0.2, onset_run=3)
# OSC_POSE actions (robomimic Can): translation deltas 0-2 compared by direction, gripper 6 as a command.
CAN_OSC_TRANSLATION_DIMS = (0, 1, 2)
CAN_OSC_GRIPPER_DIMS = (6,)

PRESETS.update({
    "action_onset": Preset(
        _ACTION_ONSET,
        "Action onset on every observation and action column: unconstrained DTW of the failure to the "
        "success; fork = first failure frame whose action direction disagrees with every success action near "
        "the aligned state (divergence > 0.2 for 3 frames), walked back while > 0.1. Not in the paper.",
    ),
    "action_onset_can": Preset(
        _ACTION_ONSET.replace(obs_dims=CAN_LOWDIM_POSITION_DIMS, action_dims=CAN_OSC_TRANSLATION_DIMS,
                              discrete_action_dims=CAN_OSC_GRIPPER_DIMS),
        "action_onset on the Can layout: positions and finger opening aligned (no quaternions), OSC "
        "translation compared by direction, the gripper command as a discrete command. Not in the paper.",
    ),
})

# Action CUSUM (docs/fork_accuracy.md): the action-onset divergence plus two terms that see a fork the direction
# misses - the size of the action difference (L2 over the translation columns / 2.5: a change of speed, or a
# re-aim while moving at full speed) and the can's position relative to the gripper (L2 in metres / 0.3: a
# grasp lined up beside the can) - with a one-sided CUSUM instead of the threshold run: the fork is where the
# first excursion that accumulates 1.3 above 0.15 per frame begins. 2.5, 0.3, 0.15 and 1.3 (inside a plateau)
# were chosen on the 100-pair mixed-mode and the 100-pair toss files; a third file (seed 2) is the test.
CAN_LOWDIM_CAN_TO_EEF_DIMS = (9, 10, 11)
PRESETS.update({
    "action_cusum_can": Preset(
        PRESETS["action_onset_can"].config.replace(action_raw_scale=2.5, relative_dims=CAN_LOWDIM_CAN_TO_EEF_DIMS,
                                                   relative_scale=0.3, onset_detector="cusum",
                                                   cusum_reference=0.15, cusum_height=1.3),
        "action_onset_can plus the action-size term (L2 translation difference / 2.5) and the can-to-gripper "
        "position term (L2 metres / 0.3), with a CUSUM detector (reference 0.15, height 1.3): fork = start of "
        "the first sustained disagreement. Needs the Can state and OSC action layout. Not in the paper.",
    ),
})

# The self-calibrating, layout-free detector (core/auto.py): no column index and no constant in any dataset's
# units; quantile 0.925 and false alarm 0.2 are the middle of the plateau found on the development files
# (docs/fork_accuracy.md, "auto").
def _auto_preset():
    from lerobot_fork.core.auto import AutoConfig

    return Preset(AutoConfig(), "Self-calibrating detector: every column in units of how much two successes from "
                                "nearby starts disagree in it; fork = start of the first CUSUM excursion that "
                                "no more than 20 % of success-vs-success comparisons reach. Reads the action "
                                "columns' roles (continuous, discrete). Not in the paper.")


PRESETS["auto"] = _auto_preset()

# The preset a caller gets when it names none (docs/fork_accuracy.md has the numbers that decided it).
DEFAULT_PRESET = "auto"


def get_preset(name: str, **overrides):
    """The config of a named preset (a MinerConfig, or the auto detector's AutoConfig), with overrides."""
    try:
        config = PRESETS[name].config
    except KeyError:
        raise ForkError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None
    return config.replace(**overrides) if overrides else config
