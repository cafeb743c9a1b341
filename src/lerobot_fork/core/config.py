"""The paper's miner config (MinerConfig: the knobs of Sec. III-C and Appendix B, with the paper's defaults) and
the named presets: the paper's Tables XI and XIII and the detectors of docs/fork_accuracy.md. A preset is data:
a detector (core/detectors.py), its config, the dataset column roles it reads, and what it does."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_fork.core.action_onset import ActionOnsetConfig
from lerobot_fork.core.auto import AutoConfig
from lerobot_fork.core.knobs import ALIGNMENTS, DTW_STEPS, Knobs, check_alignment, check_choice, check_window
from lerobot_fork.core.onset import OnsetConfig
from lerobot_fork.errors import ForkError

__all__ = ["ALIGNMENTS", "DEFAULT_LATENT_PRESET", "DEFAULT_PRESET", "DTW_STEPS", "PRESETS", "SELECTIONS", "MinerConfig",
           "Preset", "default_preset", "get_preset"]

SELECTIONS = ("earliest", "argmax_candidate", "argmax")


@dataclass(frozen=True)
class MinerConfig(Knobs):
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

    detector = "paper"

    def __post_init__(self):
        check_window(self)
        for name in ("score_quantile", "state_quantile", "future_quantile"):
            q = getattr(self, name)
            if q is not None and not 0.0 <= q <= 1.0:
                raise ForkError(f"{name} must be in [0, 1] or None, got {q}")
        check_alignment(self)
        check_choice("selection", self.selection, SELECTIONS)
        if not (self.use_action or self.use_state or self.use_future):
            raise ForkError("at least one score term (use_action, use_state, use_future) must be on")

    @property
    def min_length(self) -> int:
        """Shortest attempt the miner accepts: one full action chunk plus the future offset."""
        return self.chunk + self.future


ACTION_ROLES = ("continuous_actions", "discrete_actions")  # the action columns' roles (curation.roles)


@dataclass(frozen=True)
class Preset:
    """A named detector setting: the detector's name, its config, the dataset column roles it reads (keywords of
    core.detectors.mine, e.g. ACTION_ROLES; () = none: it reads every column, or fixed column indices) and what
    it does."""

    detector: str
    config: object
    roles: tuple[str, ...] = ()
    doc: str = field(default="", compare=False)

    def __post_init__(self):
        if self.config.detector != self.detector:
            raise ForkError(f"preset for detector {self.detector!r} holds a {self.config.detector} config")


def _paper(config: MinerConfig, doc: str) -> Preset:
    return Preset("paper", config, (), doc)


_PAPER = MinerConfig()

# Table XI (selection-rule sensitivity) and Table XIII (score-term ablations). Choices where the paper
# leaves a variant open are written in each doc string. Ablations change only the score terms; the gates
# stay as in the default rule unless the variant's name says otherwise.
PRESETS: dict[str, Preset] = {
    "paper": _paper(_PAPER, "The paper's default rule (Sec. III-C), time alignment."),
    "paper_dtw": _paper(_PAPER.replace(align="dtw"), "The default rule with banded-DTW progress alignment."),
    "argmax_gate": _paper(
        _PAPER.replace(selection="argmax_candidate"),
        "Best-scoring candidate instead of the earliest one (Table XI 'argmax_gate').",
    ),
    "full_no_gates": _paper(
        _PAPER.replace(state_quantile=None, future_quantile=None),
        "Full score; the d_o and d_+ gates are off, the top-quintile gate and earliest rule stay (Table XI).",
    ),
    "future6": _paper(_PAPER.replace(future=6), "Future offset Delta = 6 (Table XI)."),
    "future24": _paper(_PAPER.replace(future=24), "Future offset Delta = 24 (Table XI)."),
    "loose_gates": _paper(
        _PAPER.replace(score_quantile=0.7, state_quantile=0.7, future_quantile=0.6),
        "Looser gates: top 30 % score, d_o <= p70, d_+ >= p60 (the paper gives no values; our choice).",
    ),
    "smooth1": _paper(_PAPER.replace(smooth_width=1), "No score smoothing (Table XI)."),
    "state_future": _paper(
        _PAPER.replace(use_action=False),
        "Score = exp(-d_o/sigma_o) * sigmoid(d_+); no action term (Table XI 'state_future'; the same score "
        "as Table XIII 'current-state gate + future').",
    ),
    "action_only": _paper(
        _PAPER.replace(use_state=False, use_future=False), "Score = d_a (Table XIII 'Action only')."
    ),
    "action_future": _paper(_PAPER.replace(use_state=False), "Score = d_a * sigmoid(d_+) (Table XIII)."),
    "state_gate_future": _paper(
        _PAPER.replace(use_action=False),
        "Score = exp(-d_o/sigma_o) * sigmoid(d_+) (Table XIII 'Current-state gate + future'); the paper's "
        "'gate' is the soft factor exp(-d_o/sigma_o), so this equals state_future.",
    ),
    "action_state_gate": _paper(
        _PAPER.replace(use_future=False), "Score = d_a * exp(-d_o/sigma_o) (Table XIII)."
    ),
    "future_only": _paper(
        _PAPER.replace(use_action=False, use_state=False),
        "Score = sigmoid((d_+ - m_+)/mad_+), monotone in d_+ (Table XIII 'Future state only').",
    ),
}


# Divergence onset (core/onset.py, docs/fork_accuracy.md): align by DTW, then walk back from the first frame
# where the z-scored state distance stays above onset_threshold to where it last stopped rising.
_ONSET = OnsetConfig()

# Columns of the 23-D low-dim Can state as `lerobot-fork convert robomimic` writes it (observation.state =
# eef_pos 0-2, eef_quat 3-6, gripper_qpos 7-8; observation.environment_state = robosuite 1.5 `object`:
# can-to-eef pos 9-11, can-to-eef quat 12-15, can pos 16-18, can quat 19-22): positions and finger opening,
# no quaternions (the can-to-eef quaternion flips sign between q and -q from one frame to the next). The _can
# presets hold these indices instead of reading the dataset's column roles.
CAN_LOWDIM_POSITION_DIMS = (0, 1, 2, 7, 8, 9, 10, 11, 16, 17, 18)

PRESETS.update({
    "onset": Preset(
        "onset", _ONSET, (),
        "Divergence onset on every observation column: DTW alignment (z-scored observations, radius 25); "
        "divergence = z-scored aligned state distance; fork = the last frame where it was still rising before "
        "it first stays above 1.5 for 3 frames. Not in the paper.",
    ),
    "onset_can": Preset(
        "onset", _ONSET.replace(obs_dims=CAN_LOWDIM_POSITION_DIMS), (),
        "onset on the Can low-dim positions and finger opening only (CAN_LOWDIM_POSITION_DIMS: quaternions "
        "dropped). Hard-codes the 23-D Can state layout's column indices (reads no column roles). Not in the "
        "paper.",
    ),
})

# Action onset (core/action_onset.py, docs/fork_accuracy.md): the first failure frame whose action the success
# never took at the DTW-aligned state and that keeps disagreeing. Threshold 0.2, run 3, floor 0.1 and the
# tolerances 1 / 3 were chosen on the even pair ids of the 100-pair mixed-mode file (odd ids held out).
_ACTION_ONSET = ActionOnsetConfig()
# OSC_POSE actions (robomimic Can): translation deltas 0-2 compared by direction, gripper 6 as a command.
CAN_OSC_TRANSLATION_DIMS = (0, 1, 2)
CAN_OSC_GRIPPER_DIMS = (6,)

PRESETS.update({
    "action_onset": Preset(
        "action_onset", _ACTION_ONSET, (),
        "Action onset on every observation and action column: unconstrained DTW of the failure to the "
        "success; fork = first failure frame whose action direction disagrees with every success action near "
        "the aligned state (divergence > 0.2 for 3 frames), walked back while > 0.1. Not in the paper.",
    ),
    "action_onset_can": Preset(
        "action_onset", _ACTION_ONSET.replace(obs_dims=CAN_LOWDIM_POSITION_DIMS, action_dims=CAN_OSC_TRANSLATION_DIMS,
                                              discrete_action_dims=CAN_OSC_GRIPPER_DIMS), (),
        "action_onset on the Can layout: positions and finger opening aligned (no quaternions), OSC "
        "translation compared by direction, the gripper command as a discrete command. Hard-codes the Can state "
        "and OSC action layouts' column indices (reads no column roles). Not in the paper.",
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
        "action_onset",
        PRESETS["action_onset_can"].config.replace(action_raw_scale=2.5, relative_dims=CAN_LOWDIM_CAN_TO_EEF_DIMS,
                                                   relative_scale=0.3, onset_detector="cusum",
                                                   cusum_reference=0.15, cusum_height=1.3), (),
        "action_onset_can plus the action-size term (L2 translation difference / 2.5) and the can-to-gripper "
        "position term (L2 metres / 0.3), with a CUSUM detector (reference 0.15, height 1.3): fork = start of "
        "the first sustained disagreement. Hard-codes the Can state and OSC action layouts' column indices "
        "(reads no column roles). Not in the paper.",
    ),
})

# The self-calibrating, layout-free detector (core/auto.py): no column index and no constant in any dataset's
# units; quantile 0.925 and false alarm 0.2 are the middle of the plateau found on the development files, the
# flank quantile 0.75 the null's upper quartile (docs/fork_accuracy.md, "auto").
PRESETS["auto"] = Preset(
    "auto", AutoConfig(), ACTION_ROLES,
    "Self-calibrating detector: every column in units of how much two successes from nearby starts disagree in "
    "it; fork = start of the first CUSUM excursion that no more than 20 % of success-vs-success comparisons "
    "reach, dated back over its rising flank (the frames before it above the null's upper quartile). Reads the "
    "action columns' roles (continuous, discrete). Not in the paper.",
)

# auto on frozen-encoder latents: the observations first projected onto the Fisher directions of the successes'
# phase in 20 bins (5 % of the task each, the runtime monitor's phase bins), learned on the successes alone
# (core/auto.py, step 0); forks dated back over the frames above the null's 60 % quantile of e, the middle of the
# 0.5-0.7 plateau of the rendered development files (docs/fork_accuracy.md has the numbers that chose both).
PRESETS["auto_latent"] = Preset(
    "auto", AutoConfig(phase_bins=20, flank=0.6), ACTION_ROLES,
    "auto for image-embedding observations (--space latent): the latents projected onto the directions that tell "
    "the successes' phase (20 time-normalized bins) apart, learned on the successes, then auto. Not in the paper.",
)

# The preset a caller gets when it names none (docs/fork_accuracy.md has the numbers that decided it), and the one
# for observations from a frozen image encoder.
DEFAULT_PRESET = "auto"
DEFAULT_LATENT_PRESET = "auto_latent"


def default_preset(space: str) -> str:
    """The preset a caller gets without naming one: auto_latent where the observations hold image latents (latent,
    hybrid: there the latent block swamps the state for auto, docs/fork_accuracy.md), auto on state."""
    return DEFAULT_LATENT_PRESET if space in ("latent", "hybrid") else DEFAULT_PRESET


def get_preset(name: str, **overrides):
    """The config of a named preset, with overrides (ForkError for a knob its detector does not have)."""
    try:
        config = PRESETS[name].config
    except KeyError:
        raise ForkError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None
    return config.replace(**overrides) if overrides else config
