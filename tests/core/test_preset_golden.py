"""Every preset's config hash and forks are those of the code before the detectors were split into one module each
(commit 6f8f1e5; golden file by scripts/dev/preset_golden.py): curated datasets record these hashes."""

import json
import sys
from pathlib import Path

import pytest

from lerobot_fork.core.config import PRESETS, get_preset

sys.path.insert(0, str(Path(__file__).parents[2] / "scripts" / "dev"))
from preset_golden import OVERRIDES, preset_forks

GOLDEN = json.loads((Path(__file__).parent / "data" / "preset_golden.json").read_text())


def test_every_preset_keeps_its_name_and_hash():
    assert {name: get_preset(name).hash() for name in PRESETS} == GOLDEN["hashes"]


@pytest.mark.parametrize("name", sorted(OVERRIDES))
def test_configs_off_the_presets_keep_their_hash(name):
    preset, overrides = OVERRIDES[name]
    assert get_preset(preset, **overrides).hash() == GOLDEN["override_hashes"][name]


FORK_KEYS = ("tau_s", "tau_f", "keep_len")


def _moved(key: str, got: dict, want: dict) -> bool:
    """The sample's entries must be identical, signal bytes included. The planted pairs are synthesized with
    numpy's transcendental functions, whose last bits differ between CPUs (an AMD EPYC against the machine that
    wrote the golden file: other signal bytes, and in 1 of 216 planted entries one pair's fork 4 steps off, a
    threshold met by a last-bit difference): there, no signal hash, the fallback flags equal, and at most one pair
    per entry off by at most 4 steps. A change of a detector moves far more than that."""
    if "/planted_" not in key:
        return got != want
    if got["pair_ids"] != want["pair_ids"] or got["fallback"] != want["fallback"]:
        return True
    off = {i for k in FORK_KEYS for i, (a, b) in enumerate(zip(got[k], want[k], strict=True)) if a != b}
    worst = max((abs(a - b) for k in FORK_KEYS for a, b in zip(got[k], want[k], strict=True)), default=0)
    return len(off) > 1 or worst > 4


def test_every_preset_gives_bit_identical_forks():
    forks = preset_forks()["forks"]
    assert sorted(forks) == sorted(GOLDEN["forks"])
    moved = [key for key in GOLDEN["forks"] if _moved(key, forks[key], GOLDEN["forks"][key])]
    assert not moved, moved
    assert any("/planted_" not in key for key in GOLDEN["forks"])  # the sample's entries are compared exactly


def test_a_moved_fork_is_caught():
    key = next(k for k in GOLDEN["forks"] if "/planted_" in k)
    want = GOLDEN["forks"][key]
    shifted = {**want, "tau_f": [t + 5 for t in want["tau_f"]]}
    assert _moved(key, shifted, want) and not _moved(key, want, want)
    sample = next(k for k in GOLDEN["forks"] if "/planted_" not in k)
    assert _moved(sample, {**GOLDEN["forks"][sample], "signals_sha256": "0"}, GOLDEN["forks"][sample])
