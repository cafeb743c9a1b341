"""The detector registry (core/detectors.py), its configs, the presets as data, and the CLI on every preset."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from lerobot_fork.core import ActionOnsetConfig, AutoConfig, MinerConfig, OnsetConfig, get_preset, mine_pair
from lerobot_fork.core.config import ACTION_ROLES, PRESETS, Preset
from lerobot_fork.core.detectors import DETECTORS, mine
from lerobot_fork.core.onset import mine_onset
from lerobot_fork.core.select import SELECTION_CODES
from lerobot_fork.core.synthetic import planted_task
from lerobot_fork.errors import ForkError

CONFIGS = (MinerConfig(), OnsetConfig(), ActionOnsetConfig(), AutoConfig())
PAPER_KNOBS = {"chunk", "future", "smooth_width", "min_prefix", "score_quantile", "state_quantile", "future_quantile",
               "selection", "align", "dtw_radius", "dtw_step", "use_action", "use_state", "use_future"}


def test_miner_config_holds_the_papers_knobs_only_and_its_kernel_has_no_onset_rule():
    assert set(MinerConfig.knobs()) == PAPER_KNOBS
    assert set(SELECTION_CODES) == {"earliest", "argmax_candidate", "argmax"}
    with pytest.raises(ForkError, match="selection"):
        MinerConfig(selection="onset")


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: c.detector)
def test_every_detector_config_is_frozen_and_registered(config):
    assert isinstance(config, DETECTORS[config.detector].config)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.min_prefix = 3
    assert config.to_dict()["detector"] == config.detector and config.to_dict()["min_prefix"] == 12
    assert config.replace(min_prefix=20).min_prefix == 20 and config.replace(min_prefix=20).hash() != config.hash()
    assert config.align in ("time", "dtw") and config.min_length >= 1
    with pytest.raises(ForkError, match="min_prefix"):
        config.replace(min_prefix=-1)


@pytest.mark.parametrize(("preset", "knob"), [("paper", "obs_dims"), ("onset", "score_quantile"),
                                              ("action_onset", "chunk"), ("auto", "align")])
def test_a_knob_a_detector_lacks_is_named(preset, knob):
    with pytest.raises(ForkError, match=f"detector has no {knob}") as err:
        get_preset(preset, **{knob: 1})
    assert err.value.key == knob


def test_presets_are_data():
    for name, preset in PRESETS.items():
        detector = DETECTORS[preset.detector]
        assert isinstance(preset.config, detector.config) and preset.doc, name
        assert set(preset.roles) <= set(ACTION_ROLES) & set(detector.context), name
        if name.endswith("_can"):  # fixed Can column indices, no roles
            assert preset.roles == () and "Hard-codes" in preset.doc
    assert PRESETS["auto"].roles == ACTION_ROLES and PRESETS["paper"].roles == ()
    with pytest.raises(ForkError, match="holds a paper config"):
        Preset("onset", MinerConfig())


def test_mine_dispatches_through_the_registry():
    pairs = [p[:4] for p in planted_task(np.random.default_rng(0), pairs=4)]
    a, b = mine(pairs, OnsetConfig()), mine_onset(pairs, OnsetConfig())
    np.testing.assert_array_equal(a.tau_f, b.tau_f)
    assert mine_pair(*pairs[0], ActionOnsetConfig()).tau_f == mine(pairs, ActionOnsetConfig()).tau_f[0]
    with pytest.raises(ForkError, match="unknown detector config"):
        mine(pairs, object())


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_curate_config_applies_the_overrides_a_preset_has(name):
    from lerobot_fork.curation.curate import CurateConfig

    config = get_preset(name)
    assert CurateConfig(preset=name).miner() == config
    for knob, value in (("align", "time"), ("chunk", 3), ("future", 2), ("min_prefix", 20)):
        cli = CurateConfig(preset=name, **{knob: value})
        if knob in config.knobs():
            assert getattr(cli.miner(), knob) == value
        else:
            with pytest.raises(ForkError, match=f"has no {knob}"):
                cli.miner()


@pytest.fixture(scope="module")
def can_sample(tmp_path_factory):
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = tmp_path_factory.mktemp("can") / "sample"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
    return root


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_cli_curates_with_every_preset(name, can_sample, tmp_path):
    from lerobot_fork.cli import main

    out = tmp_path / "out"
    assert main(["curate", "--repo-id", "local/can_sample", "--root", str(can_sample), "--output-repo-id", "local/o",
                 "--output-root", str(out), "--no-report", "--preset", name]) == 0
    record = json.loads((out / "meta" / "lerobot_fork_curation.json").read_text())
    assert record["config_hash"] == get_preset(name).hash()


def test_cli_evaluates_every_preset_at_every_alignment_it_has(can_sample, tmp_path):
    from lerobot_fork.cli import main

    assert main(["evaluate-forks", "--repo-id", "local/can_sample", "--root", str(can_sample), "--out",
                 str(tmp_path / "acc"), "--presets", *PRESETS]) == 0
    per_pair = pd.read_csv(tmp_path / "acc" / "per_pair.csv")
    aligns = per_pair.groupby("preset")["align"].agg(lambda a: tuple(sorted(set(a)))).to_dict()
    assert aligns == {name: ("dtw",) if PRESETS[name].detector == "auto" else ("dtw", "time") for name in PRESETS}
