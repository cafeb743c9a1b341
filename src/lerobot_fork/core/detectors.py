"""Fork detectors by name, each in its own module with its own frozen config: the paper's scored miner
(core/mine.py), divergence onset (core/onset.py), action onset (core/action_onset.py) and the self-calibrating
`auto` (core/auto.py). `mine` runs whichever a config belongs to and returns a BatchForks either way, so the
curation, the report and evaluate-forks do not care which detector found a fork."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from lerobot_fork.core.action_onset import ActionOnsetConfig, mine_action_onset
from lerobot_fork.core.auto import AutoConfig, Calibration, calibrate, mine_auto
from lerobot_fork.core.config import MinerConfig
from lerobot_fork.core.forks import BatchForks, action_columns
from lerobot_fork.core.mine import mine_pairs
from lerobot_fork.core.onset import OnsetConfig, mine_onset
from lerobot_fork.errors import ForkError

__all__ = ["DETECTORS", "Detector", "calibration_of", "mine", "mine_auto"]


@dataclass(frozen=True)
class Detector:
    config: type  # its frozen config class (config.detector = its name)
    mine: Callable  # (pairs, config, pair_ids, **context) -> BatchForks
    context: tuple[str, ...] = ()  # the keywords of `mine` beyond the pairs it reads
    calibrate: Callable | None = None  # (successes, config, continuous_actions, discrete_actions) -> Calibration


def _calibrate_auto(successes, config: AutoConfig, continuous_actions, discrete_actions) -> Calibration:
    if len(successes) < 2:
        return calibrate(successes, (), (), config)  # its error: too few successes
    cont, disc = action_columns(continuous_actions, discrete_actions, successes[0][1].shape[1])
    return calibrate(successes, cont, disc, config)


DETECTORS = {
    "paper": Detector(MinerConfig, mine_pairs),
    "onset": Detector(OnsetConfig, mine_onset),
    "action_onset": Detector(ActionOnsetConfig, mine_action_onset),
    "auto": Detector(AutoConfig, mine_auto, ("continuous_actions", "discrete_actions", "successes", "calibration"),
                     _calibrate_auto),
}


def calibration_of(config, successes: Sequence, continuous_actions: Sequence[int] | None = None,
                   discrete_actions: Sequence[int] = ()) -> Calibration | None:
    """What a calibrating detector (auto) learns from successes [(obs, act), ...] before mining, so that every batch
    of pairs can be mined with it (`mine(..., calibration=)`) wherever it runs; None for the other detectors."""
    detector = _detector(config)
    if detector.calibrate is None:
        return None
    return detector.calibrate(successes, config, continuous_actions, discrete_actions)


def _detector(config) -> Detector:
    detector = DETECTORS.get(getattr(config, "detector", None))
    if detector is None or not isinstance(config, detector.config):
        raise ForkError(f"unknown detector config {type(config).__name__}; known: "
                        f"{', '.join(d.config.__name__ for d in DETECTORS.values())}")
    return detector


def mine(pairs: Sequence, config, pair_ids: Sequence | None = None, *, continuous_actions: Sequence[int] | None = None,
         discrete_actions: Sequence[int] = (), successes: Sequence | None = None,
         calibration: Calibration | None = None) -> BatchForks:
    """Forks of pairs (obs_s, act_s, obs_f, act_f) with any detector's config.

    The rest is read by the detectors whose `context` names it (auto): continuous_actions / discrete_actions, the
    action columns' roles (None: every column not discrete is continuous); successes [(obs, act), ...] to
    calibrate on (None: the successes of the pairs); or a `calibration` to reuse."""
    detector = _detector(config)
    context = {"continuous_actions": continuous_actions, "discrete_actions": discrete_actions,
               "successes": successes, "calibration": calibration}
    return detector.mine(pairs, config, pair_ids, **{k: context[k] for k in detector.context})
