"""CoP-Miner's numeric core: numpy (and numba) arrays in, frozen dataclasses out. No I/O and no
lerobot / h5py / robosuite / torch import anywhere in this subpackage."""

from lerobot_fork.core.action_onset import ActionOnsetConfig
from lerobot_fork.core.auto import AutoConfig
from lerobot_fork.core.config import PRESETS, MinerConfig, get_preset
from lerobot_fork.core.mine import BatchForks, PairFork, mine_packed, mine_pair, mine_pairs
from lerobot_fork.core.onset import OnsetConfig
from lerobot_fork.core.pairing import (
    PairManifest,
    auto_pair_distance,
    build_nearest_manifest,
    build_pair_manifest,
)
from lerobot_fork.core.rules import RULES, Curation, FailureFork, FailureForks, apply_rule
from lerobot_fork.core.splits import split_pairs

__all__ = [
    "PRESETS",
    "RULES",
    "ActionOnsetConfig",
    "AutoConfig",
    "BatchForks",
    "Curation",
    "FailureFork",
    "FailureForks",
    "MinerConfig",
    "OnsetConfig",
    "PairFork",
    "PairManifest",
    "apply_rule",
    "auto_pair_distance",
    "build_nearest_manifest",
    "build_pair_manifest",
    "get_preset",
    "mine_packed",
    "mine_pair",
    "mine_pairs",
    "split_pairs",
]
