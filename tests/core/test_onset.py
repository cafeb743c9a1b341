"""The divergence-onset detector (core/onset.py, presets onset / onset_can) and its obs_dims knob."""

import numpy as np
import pytest

from lerobot_fork.core import MinerConfig, OnsetConfig, get_preset, mine_pair, mine_pairs
from lerobot_fork.core.config import DEFAULT_PRESET, PRESETS
from lerobot_fork.core.onset import onset_index
from lerobot_fork.core.synthetic import planted_pair
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import planted_fork_errors


def test_onset_walks_back_from_the_first_sustained_run():
    # 2.0 at index 4 starts the first run of 3 frames above 1.5; e rises from index 1 on, so the fork is 1
    e = np.array([0.2, 0.1, 0.3, 0.9, 2.0, 2.5, 3.0, 0.4])
    assert onset_index(e, 1.5, 3) == (1, False)


def test_onset_ignores_a_short_blip_and_accepts_a_run_cut_by_the_end():
    e = np.array([0.0, 2.0, 0.0, 0.1, 0.2, 0.5, 1.6, 1.7])  # the blip at 1 lasts 1 frame; 6-7 runs to the end
    assert onset_index(e, 1.5, 3) == (2, False)


def test_onset_without_a_run_falls_back_to_the_argmax():
    e = np.array([0.0, 0.3, 0.2, 0.6, 1.0, 0.4])
    assert onset_index(e, 1.5, 3) == (2, True)


def test_onset_on_a_hand_built_pair():
    # 1-D observation: the success climbs 0..9; the failure follows it to frame 5, then runs away
    obs_s = np.arange(10.0)[:, None]
    obs_f = obs_s.copy()
    obs_f[6:, 0] += np.array([4.0, 8.0, 12.0, 16.0])
    act = np.zeros((10, 1))
    res = mine_pair(obs_s, act, obs_f, act, get_preset("onset", align="time"))
    # z-scored divergence is 0 through frame 5 and rises from frame 6: the walk back stops at frame 5
    assert (res.tau_s, res.tau_f, res.fallback) == (5, 5, False)
    assert np.array_equal(res.score, res.score_raw) and res.score[:6].max() == 0.0


def test_onset_finds_planted_forks():
    errors = planted_fork_errors(get_preset("onset"))
    assert np.median(errors) <= 1 and np.mean(errors <= 4) >= 0.8, errors


def test_obs_dims_equals_mining_the_selected_columns():
    rng = np.random.default_rng(3)
    obs_s, act_s, obs_f, act_f, _ = planted_pair(rng, 100, 50, 110, dim=6)
    junk = rng.normal(size=(1, 2)) * 100.0  # extra columns that must not matter
    wide_s = np.c_[obs_s, np.repeat(junk, 100, 0) + rng.normal(size=(100, 2))]
    wide_f = np.c_[obs_f, np.repeat(junk, 110, 0) + rng.normal(size=(110, 2))]
    config = get_preset("onset")
    narrow = mine_pair(obs_s, act_s, obs_f, act_f, config)
    picked = mine_pair(wide_s, act_s, wide_f, act_f, config.replace(obs_dims=tuple(range(6))))
    assert (narrow.tau_s, narrow.tau_f) == (picked.tau_s, picked.tau_f)
    assert np.array_equal(narrow.score, picked.score)
    with pytest.raises(ForkError, match="obs_dims"):
        mine_pairs([(obs_s, act_s, obs_f, act_f)], config.replace(obs_dims=(0, 6)))
    with pytest.raises(ForkError, match="obs_dims"):
        OnsetConfig(obs_dims=(1, 1))


def test_paper_and_onset_hashes():
    assert MinerConfig().hash() == "3c6ff2307036"  # the hash before obs_dims / onset_* existed
    assert MinerConfig(align="dtw").hash() == "8ab292c67b75"
    assert OnsetConfig().hash() == "8d392f48f1db"  # the hash of MinerConfig(selection="onset", ...) before the split
    assert OnsetConfig(onset_run=4).hash() != OnsetConfig().hash()


def test_onset_presets_are_documented_and_the_default_is_auto():
    for name in ("onset", "onset_can"):
        assert PRESETS[name].doc and PRESETS[name].detector == "onset" and isinstance(PRESETS[name].config, OnsetConfig)
    assert DEFAULT_PRESET == "auto" and PRESETS[DEFAULT_PRESET].detector == "auto"
    assert PRESETS["paper"].config == MinerConfig()  # the paper's rule stays selectable, unchanged
