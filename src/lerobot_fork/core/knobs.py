"""What every detector's config shares: replace / to_dict / hash, and the checks their __post_init__ run.

Hashes are recorded beside curated data. Before each detector had its own config, one MinerConfig held every
knob; a config's hash is still the hash of that old MinerConfig's dict (`_OLD_MINER`, updated by the config's
knobs and by the values its presets had for the knobs it no longer has, `legacy`), with the knobs added after
the paper's set dropped where they equal their old defaults. So every hash written before stays valid. The auto
detector (`legacy = None`) hashes its own knobs and its name, less the knobs added later (`added`) where they
equal the value that gives the detector from before them (their default, or, for a knob that changed the
default's forks, such as auto's flank, its "off" value: the new default then has a new hash).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import ClassVar

from lerobot_fork.errors import ForkError

ALIGNMENTS = ("time", "dtw")
DTW_STEPS = ("slope2", "symmetric")

# The old MinerConfig's knobs at their defaults: the paper's set, then those added after it. History, not
# configuration: a change here changes recorded hashes.
_PAPER_KNOBS = {"chunk": 8, "future": 12, "smooth_width": 5, "min_prefix": 12, "score_quantile": 0.8,
                "state_quantile": 0.6, "future_quantile": 0.7, "selection": "earliest", "align": "time",
                "dtw_radius": 25, "dtw_step": "symmetric", "use_action": True, "use_state": True, "use_future": True}
_LATER_KNOBS = {"obs_dims": None, "onset_threshold": 1.5, "onset_run": 3, "action_dims": None,
                "discrete_action_dims": (), "action_eps": 0.2, "action_tolerance": 1, "discrete_tolerance": 3,
                "onset_floor": 0.1, "action_raw_scale": 0.0, "onset_detector": "run", "cusum_reference": 0.12,
                "cusum_height": 1.6, "relative_dims": (), "relative_scale": 0.3}
_OLD_MINER = {**_PAPER_KNOBS, **_LATER_KNOBS}


class Knobs:
    """Mixin of the frozen detector configs; a subclass sets `detector` (its name in core/detectors.py) and
    `legacy` (see module doc)."""

    detector: ClassVar[str] = ""
    legacy: ClassVar[dict | None] = {}
    added: ClassVar[dict] = {}  # knobs added after the detector's hashes were first recorded, at their old-behaviour value

    @classmethod
    def knobs(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes):
        unknown = [k for k in changes if k not in self.knobs()]
        if unknown:
            raise ForkError(f"the {self.detector} detector has no {', '.join(unknown)} (its knobs: "
                            f"{', '.join(self.knobs())})", key=unknown[0])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return {"detector": self.detector, **dataclasses.asdict(self)}

    def hash(self) -> str:
        """Stable short hash of every knob, recorded beside curated data (module doc)."""
        if self.legacy is None:
            d = {k: v for k, v in self.to_dict().items() if k not in self.added or v != self.added[k]}
        else:
            d = {**_OLD_MINER, **self.legacy, **dataclasses.asdict(self)}
            d = {k: v for k, v in d.items() if k not in _LATER_KNOBS or v != _LATER_KNOBS[k]}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def check_choice(name: str, value, choices: tuple):
    if value not in choices:
        raise ForkError(f"{name} must be one of {choices}, got {value!r}")


def check_alignment(config):
    """align, and the DTW knobs where the config has them."""
    check_choice("align", config.align, ALIGNMENTS)
    if "dtw_step" in config.knobs():
        check_choice("dtw_step", config.dtw_step, DTW_STEPS)
        if config.dtw_radius < 0:
            raise ForkError(f"dtw_radius must be >= 0, got {config.dtw_radius}")


def check_window(config):
    """The valid range of the paper's signals (chunk, future) and the smoothing and prefix knobs."""
    if config.chunk < 1 or config.future < 0 or config.smooth_width < 1 or config.min_prefix < 0:
        raise ForkError(f"chunk >= 1, future >= 0, smooth_width >= 1, min_prefix >= 0 required: {config}")


def check_run(config):
    if not config.onset_threshold > 0 or config.onset_run < 1:
        raise ForkError(f"onset_threshold > 0 and onset_run >= 1 required, got {config.onset_threshold}, "
                        f"{config.onset_run}")


def check_columns(config, name: str, may_be_empty: bool = True):
    """A knob of column indices: distinct, non-negative, or None; stored as a tuple (a CLI list hashes too)."""
    dims = getattr(config, name)
    if dims is None:
        return
    dims = tuple(dims)
    if (not dims and not may_be_empty) or len(set(dims)) != len(dims) or any(int(d) != d or d < 0 for d in dims):
        raise ForkError(f"{name} must be distinct non-negative column indices or None, got {getattr(config, name)}")
    object.__setattr__(config, name, tuple(int(d) for d in dims))
