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


def test_every_preset_gives_bit_identical_forks():
    forks = preset_forks()["forks"]
    assert sorted(forks) == sorted(GOLDEN["forks"])
    moved = [key for key in GOLDEN["forks"] if forks[key] != GOLDEN["forks"][key]]
    assert not moved, moved
