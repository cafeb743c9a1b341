"""The action-onset detector (core/action_onset.py, presets action_onset / action_onset_can / action_cusum_can)."""

import numpy as np
import pytest

from lerobot_fork.core import ActionOnsetConfig, MinerConfig, get_preset, mine_pair, mine_pairs
from lerobot_fork.core.action_onset import behaviour_divergence, cusum_onset, onset_above_floor
from lerobot_fork.core.align import dtw_ranges
from lerobot_fork.core.config import PRESETS
from lerobot_fork.core.synthetic import planted_pair
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import planted_fork_errors

NONE = np.zeros(0, np.int64)
Z = np.zeros((0, 0))  # no relative-position columns


def cols(*c):
    return np.asarray(c, np.int64)


def test_onset_above_floor_walks_back_while_above_the_floor():
    e = np.array([0.0, 0.05, 0.15, 0.3, 0.4, 0.5, 0.0])
    assert onset_above_floor(e, 0.2, 3, 0.1) == (2, False)  # run starts at 3; 0.15 > floor, 0.05 is not
    assert onset_above_floor(e, 0.2, 3, 0.2) == (3, False)


def test_onset_above_floor_skips_short_runs_and_falls_back_to_the_argmax():
    e = np.array([0.0, 0.9, 0.0, 0.3, 0.3, 0.0, 0.0])  # runs of 1 and 2 frames only
    assert onset_above_floor(e, 0.2, 3, 0.1) == (1, True)
    e = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.4])  # a run cut by the end counts
    assert onset_above_floor(e, 0.2, 3, 0.1) == (4, False)


def test_cusum_onset_finds_where_a_sustained_disagreement_starts():
    # a 2-frame blip of 0.5 accumulates 0.8 above the reference 0.1 (< height 1.0) and has drained away by
    # frame 10; the sustained run from frame 12 crosses 1.0 at frame 15 and is dated to its first frame
    e = np.array([0.0, 0.5, 0.5] + [0.0] * 9 + [0.3, 0.4, 0.4, 0.4, 0.0])
    assert cusum_onset(e, 0.1, 1.0) == (12, False)
    assert cusum_onset(np.concatenate([e[:6], e[12:]]), 0.1, 1.0) == (1, False)  # not drained: one excursion
    assert cusum_onset(e, 0.1, 0.7) == (1, False)  # a lower height takes the blip
    # a faint drift (0.15 against reference 0.1) needs 20 frames to reach 1.0: too short here -> argmax
    drift = np.full(15, 0.15)
    drift[3] = 0.2
    assert cusum_onset(drift, 0.1, 1.0) == (3, True)
    assert cusum_onset(np.full(30, 0.15), 0.1, 1.0) == (0, False)


def test_dtw_ranges_on_identical_and_repeated_sequences():
    x = np.arange(6.0)[:, None]
    lo, hi = dtw_ranges(x, x)
    assert np.array_equal(lo, np.arange(6)) and np.array_equal(hi, np.arange(6))
    y = np.array([0.0, 1.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0])[:, None]  # y dwells three frames on 1
    lo, hi = dtw_ranges(x, y)
    assert (lo[1], hi[1]) == (1, 3) and lo[0] == 0 and hi[-1] == 7
    assert np.all(np.diff(lo) >= 0) and np.all(hi >= lo) and np.all(lo[1:] <= hi[:-1] + 1)  # a connected path


def test_behaviour_divergence_direction_damping_and_commands():
    t = 8
    lo = hi = np.arange(t)
    act_s = np.tile([1.0, 0.0, -1.0], (t, 1))
    act_f = act_s.copy()
    e = behaviour_divergence(act_f, act_s, lo, hi, cols(0, 1), cols(2), 0.2, 0, 0, 0.0, Z, Z, 1.0)
    assert np.all(e == 0.0)
    act_f[5:, :2] = [-1.0, 0.0]  # opposite direction: |u_f - u_s| / 2 = 1, damped by 1 / 1.2
    act_f[2, 2] = 1.0  # the command flips for one frame
    e = behaviour_divergence(act_f, act_s, lo, hi, cols(0, 1), cols(2), 0.2, 0, 0, 0.0, Z, Z, 1.0)
    assert np.allclose(e[5:], 1.0 / 1.2) and e[2] == 1.0 and np.all(e[[0, 1, 3, 4]] == 0.0)
    # a command flip two frames ahead of the success's own flip is forgiven by a tolerance of 2
    act_s2 = act_s.copy()
    act_s2[4:, 2] = 1.0
    act_f2 = act_s.copy()
    act_f2[2:, 2] = 1.0
    strict = behaviour_divergence(act_f2, act_s2, lo, hi, NONE, cols(2), 0.2, 0, 0, 0.0, Z, Z, 1.0)
    loose = behaviour_divergence(act_f2, act_s2, lo, hi, NONE, cols(2), 0.2, 0, 2, 0.0, Z, Z, 1.0)
    assert strict[2] == strict[3] == 1.0 and np.all(loose == 0.0)
    # near-zero actions do not count as disagreement
    tiny_f, tiny_s = np.tile([1e-4, 0.0], (t, 1)), np.tile([-1e-4, 0.0], (t, 1))
    assert behaviour_divergence(tiny_f, tiny_s, lo, hi, cols(0, 1), NONE, 0.2, 0, 0, 0.0, Z, Z, 1.0).max() < 1e-3


def test_the_action_size_term():
    # same direction, half the speed: the direction term is 0; the size term is |(1,0) - (0.5,0)| / scale
    act_f = np.array([[1.0, 0.0], [1.0, 0.0]])
    act_s = np.array([[0.5, 0.0], [0.5, 0.0]])
    lo = hi = np.arange(2)
    assert behaviour_divergence(act_f, act_s, lo, hi, cols(0, 1), NONE, 0.2, 0, 0, 0.0, Z, Z, 1.0).max() == 0.0
    np.testing.assert_allclose(behaviour_divergence(act_f, act_s, lo, hi, cols(0, 1), NONE, 0.2, 0, 0, 2.5, Z, Z, 1.0), 0.2)
    # the term takes the closest success action in the window, like the direction term
    act_s[1] = [1.0, 0.0]
    np.testing.assert_allclose(behaviour_divergence(act_f, act_s, lo, hi, cols(0, 1), NONE, 0.2, 1, 0, 2.5, Z, Z, 1.0), 0.0)


def test_the_relative_position_term():
    # identical actions; the failure's object sits 6 cm off in x from frame 2 on: e = 0.06 / 0.3 there
    act = np.tile([1.0, 0.0], (4, 1))
    lo = hi = np.arange(4)
    rel_s = np.zeros((4, 3))
    rel_f = rel_s.copy()
    rel_f[2:, 0] = 0.06
    e = behaviour_divergence(act, act, lo, hi, cols(0, 1), NONE, 0.2, 0, 0, 0.0, rel_f, rel_s, 0.3)
    np.testing.assert_allclose(e, [0.0, 0.0, 0.2, 0.2])
    # ... the closest success frame in the window counts
    rel_s[3, 0] = 0.06
    e = behaviour_divergence(act, act, lo, hi, cols(0, 1), NONE, 0.2, 1, 0, 0.0, rel_f, rel_s, 0.3)
    np.testing.assert_allclose(e, [0.0, 0.0, 0.0, 0.0])


def test_action_onset_on_a_hand_built_pair():
    # both climb 0..11 with action +1; from failure frame 7 on the failure acts -1 and its state runs away
    obs_s = np.arange(12.0)[:, None]
    act_s = np.ones((12, 1))
    obs_f, act_f = obs_s.copy(), act_s.copy()
    act_f[7:] = -1.0
    obs_f[8:, 0] = 7.0 - np.arange(1, 5)
    res = mine_pair(obs_s, act_s, obs_f, act_f, get_preset("action_onset"))
    assert (res.tau_f, res.fallback) == (7, False)
    assert res.jmap[res.tau_s] <= res.tau_f and res.score.shape == (12,) and res.keep_len == 12  # min_prefix 12


@pytest.mark.parametrize("preset", ["action_onset", "action_cusum_can"])
def test_action_onset_finds_planted_forks(preset):
    config = get_preset(preset)
    if preset == "action_cusum_can":  # the planted pairs are 6-D with 3-D actions, not the Can layout
        config = config.replace(obs_dims=None, action_dims=None, discrete_action_dims=(), relative_dims=(0, 1))
    errors = planted_fork_errors(config)
    assert np.median(errors) <= 1 and np.mean(errors <= 4) >= 0.9, errors


def test_batch_equals_one_by_one_and_action_columns_are_checked():
    rng = np.random.default_rng(5)
    pairs = [planted_pair(rng, 80 + 10 * k, 40, 90, adim=4)[:4] for k in range(4)]
    config = get_preset("action_onset", action_dims=(0, 1, 2), discrete_action_dims=(3,))
    cusum = config.replace(action_raw_scale=2.5, relative_dims=(4, 5), onset_detector="cusum", obs_dims=(0, 1, 2))
    for c in (config, cusum):
        batch = mine_pairs(pairs, c)
        for k, p in enumerate(pairs):
            one = mine_pair(*p, c)
            assert (one.tau_s, one.tau_f, one.fallback) == (batch.tau_s[k], batch.tau_f[k], batch.fallback[k])
            assert np.array_equal(one.score, batch[k].score)
    with pytest.raises(ForkError, match="relative_dims"):
        mine_pairs(pairs, cusum.replace(relative_dims=(6,)))
    with pytest.raises(ForkError, match="action_dims"):
        mine_pairs(pairs, config.replace(action_dims=(0, 9)))
    with pytest.raises(ForkError, match="both"):
        ActionOnsetConfig(action_dims=(0, 3), discrete_action_dims=(3,))


def test_action_onset_hashes_and_presets_are_documented():
    assert MinerConfig().hash() == "3c6ff2307036"
    assert ActionOnsetConfig().hash() == "f9b99aabd6ca"  # MinerConfig(selection="action_onset", ...) before the split
    assert ActionOnsetConfig(action_tolerance=2).hash() != ActionOnsetConfig().hash()
    for name in ("action_onset", "action_onset_can"):
        assert PRESETS[name].doc and PRESETS[name].detector == "action_onset"
    can = PRESETS["action_onset_can"].config
    assert can.action_dims == (0, 1, 2) and can.discrete_action_dims == (6,)
    cusum = PRESETS["action_cusum_can"].config
    plain = cusum.replace(action_raw_scale=0.0, relative_dims=(), onset_detector="run", cusum_reference=0.12,
                          cusum_height=1.6)
    assert plain == can and plain.hash() == can.hash() and cusum.hash() != can.hash()
    assert PRESETS["action_cusum_can"].doc
    with pytest.raises(ForkError, match="onset_detector"):
        ActionOnsetConfig(onset_detector="page")
    with pytest.raises(ForkError, match="cusum_height"):
        ActionOnsetConfig(cusum_height=0.0)
    assert cusum.relative_dims == (9, 10, 11)
