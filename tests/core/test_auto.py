import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lerobot_fork.core import get_preset
from lerobot_fork.core.auto import AutoConfig, calibrate, cusum_alarm
from lerobot_fork.core.detectors import mine, mine_auto
from lerobot_fork.core.synthetic import planted_task
from lerobot_fork.errors import ForkError


def _errors(pairs, config=AutoConfig(), **kw):
    batch = mine_auto([p[:4] for p in pairs], config, **kw)
    return batch, np.array([int(batch.tau_f[k]) - p[4] for k, p in enumerate(pairs)])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    pairs=st.integers(4, 14),
    lo=st.integers(60, 120),
    span=st.integers(0, 60),
    warp=st.floats(0.0, 0.3),
    noise=st.floats(0.0, 0.03),
    jump=st.floats(1.0, 3.0),
    log_scale=st.floats(-3, 3),
    width=st.sampled_from([1, 3, 5]),
)
def test_planted_forks_are_never_late(seed, pairs, lo, span, warp, noise, jump, log_scale, width):
    # any scale of the data (units), any length and warp: a fork that changes the action by more than the
    # successes disagree (jump >= 1, actions of size ~1-2, noise <= 0.03) is never dated more than 2 + half the
    # smoothing width after the planted one (it may be early: a noise excursion just before it). Fainter forks
    # (jump ~0.3, as large as two successes differ) can be found late: they only stand out once the state drifts.
    rng = np.random.default_rng(seed)
    task = planted_task(rng, pairs=pairs, lengths=(lo, lo + span), noise=noise, warp=warp, jump=jump)
    scale = 10.0 ** log_scale
    task = [(os_ * scale, as_ * scale, of_ * scale, af_ * scale, f) for os_, as_, of_, af_, f in task]
    _, err = _errors(task, AutoConfig(smooth_width=width))
    assert err.max() <= 2 + width // 2, err
    # and the typical fork is not early by more than 8 (a detector that answers 0 fails), once the null has 8
    # noisy successes: with 4-6, or with noise-free successes that differ only in where they start, the null
    # has no timing variation and a failure on a warped clock differs from every success from its first frame
    if pairs >= 8 and noise >= 0.005:
        assert np.median(err) >= -8, err


def test_planted_forks_are_found_at_their_step():
    errs = np.concatenate([_errors(planted_task(np.random.default_rng(s), pairs=10))[1] for s in range(10)])
    assert np.median(np.abs(errs)) == 0 and np.mean(np.abs(errs) <= 8) >= 0.97


def test_identical_successes_give_no_false_fork():
    rng = np.random.default_rng(3)
    obs_s, act_s, *_ = planted_task(rng, pairs=1)[0]
    pairs = [(obs_s, act_s, obs_s.copy(), act_s.copy()) for _ in range(5)]
    batch = mine_auto(pairs, successes=[(obs_s, act_s)] * 5)
    assert batch.fallback.all() and (batch.flat["score"] == 0).all()
    assert batch.calibration.null_alarm_rate == 0.0
    # and a failure that does leave them is found at its step
    af = act_s.copy()
    af[40:, 0] += 0.5
    assert mine_auto([(obs_s, act_s, obs_s, af)], successes=[(obs_s, act_s)] * 5).tau_f[0] == 40


def test_units_of_one_column_do_not_move_a_fork():
    pairs = planted_task(np.random.default_rng(7), pairs=12, noise=0.02, jump=0.5)
    base, _ = _errors(pairs)
    for col, side in ((0, "obs"), (2, "obs"), (1, "act")):
        k = 0 if side == "obs" else 1
        scaled = []
        for p in pairs:
            p = [x.copy() for x in p[:4]] + [p[4]]
            p[k][:, col] *= 1000.0  # metres -> millimetres in one column of both attempts
            p[k + 2][:, col] *= 1000.0
            scaled.append(tuple(p))
        moved, _ = _errors(scaled)
        np.testing.assert_array_equal(moved.tau_f, base.tau_f)


def test_a_stale_first_frame_does_not_choose_the_null():
    # robomimic's dataset_states_to_obs writes, as every episode's first observation, what reset_to returns, whose
    # object-to-eef half is stale: the same values in every episode. With starts that differ (start_spread 1), the
    # median of the first 3 frames still tells the attempts' starts apart, so the null partners and forks hold;
    # frame 0 alone (start_frames=1) makes every start alike and the partners arbitrary
    within = {}
    for k in (1, 3):
        errs = []
        for seed in range(10):
            pairs = planted_task(np.random.default_rng(seed), pairs=12, noise=0.005, start_spread=1.0)
            stale = []
            for os_, as_, of_, af_, fork in pairs:
                os_, of_ = os_.copy(), of_.copy()
                os_[0] = of_[0] = 0.0
                stale.append((os_, as_, of_, af_, fork))
            errs.append(_errors(stale, AutoConfig(start_frames=k))[1])
        within[k] = np.mean(np.abs(np.concatenate(errs)) <= 8)
    assert within[3] >= 0.97 and within[3] > within[1], within
    with pytest.raises(ForkError, match="start_frames"):
        AutoConfig(start_frames=0)


def test_roles_and_calibration_choices():
    pairs = planted_task(np.random.default_rng(1), pairs=8)
    arrays = [p[:4] for p in pairs]
    # the pairs' own successes are the default null; passing them gives the same forks
    a = mine_auto(arrays)
    b = mine_auto(arrays, successes=[(p[0], p[1]) for p in arrays])
    np.testing.assert_array_equal(a.tau_f, b.tau_f)
    # a calibration can be reused, and `mine` dispatches on the config
    c = mine(arrays, get_preset("auto"), calibration=a.calibration)
    np.testing.assert_array_equal(a.tau_f, c.tau_f)
    assert c.config.hash() == AutoConfig().hash() != AutoConfig(quantile=0.9).hash()
    assert (c.keep_len == np.minimum(c.tf, np.maximum(12, c.tau_f))).all()
    with pytest.raises(ForkError, match="at least 2 successful"):
        mine_auto(arrays[:1])
    with pytest.raises(ForkError, match="both continuous and discrete"):
        mine_auto(arrays, continuous_actions=(0, 1), discrete_actions=(1,))
    with pytest.raises(ForkError, match="not among the 3 action columns"):
        mine_auto(arrays, discrete_actions=(5,))
    with pytest.raises(ForkError, match="quantile"):
        AutoConfig(quantile=1.0)


def test_cusum_alarm_dates_the_excursion_start():
    e = np.array([0.0, 2.0, 0.0, 0.0, 1.5, 3.0, 3.0, 0.0])
    assert cusum_alarm(e, 2.5) == (4, False)  # the 1-frame excursion at 1 is forgiven
    assert cusum_alarm(e, 100.0) == (4, True)  # no alarm: the start of the highest excursion


def test_an_excursion_restarts_after_the_failure_rejoined_the_null():
    # a bump (frames 2-5) the failure comes back from, then the fork at 12, while S is still decaying from the bump
    e = np.array([0.5, 0.5, 3.0, 3.0, 3.0, 2.0] + [0.5] * 6 + [4.0, 4.0, 4.0, 4.0])
    assert cusum_alarm(e, 8.0) == (2, False)  # without the rule: dated to the bump
    assert cusum_alarm(e, 8.0, 6) == (12, False)  # six frames back inside the null: rejoined, the fork is at 12
    assert cusum_alarm(e, 8.0, 7) == (2, False)  # ... but not after a shorter stay
    steady = np.array([0.5, 1.5, 2.0, 2.5, 3.0, 3.0, 3.0, 3.0])  # a fork that never goes back is dated as before
    assert cusum_alarm(steady, 4.0, 1) == cusum_alarm(steady, 4.0) == (1, False)


def test_a_fork_is_dated_back_over_its_rising_flank():
    # the failure leaves the successes' typical range at 10 (e above the null's upper quartile, here 0.5) and
    # crosses the upper quantile (e > 1) only at 13: dated to 10, not 13; frames at or under the level stop it
    e = np.array([0.2] * 10 + [0.6, 0.8, 0.9] + [2.0] * 8)
    assert cusum_alarm(e, 3.0) == (13, False)
    assert cusum_alarm(e, 3.0, 0, 0.5) == (10, False)
    assert cusum_alarm(e, 3.0, 0, 0.85) == (12, False)
    assert cusum_alarm(e, 100.0, 0, 0.5) == (10, True)  # the fallback's excursion too
    assert cusum_alarm(np.array([0.7, 0.7, 2.0, 2.0, 2.0]), 1.5, 0, 0.5) == (0, False)  # to the first frame at most
    bump = np.array([0.5, 0.5, 3.0, 3.0, 3.0, 2.0] + [0.6] * 6 + [4.0, 4.0, 4.0, 4.0])
    assert cusum_alarm(bump, 8.0, 6, 0.7) == (12, False)  # a return under the level is not crossed back
    assert cusum_alarm(bump, 8.0, 6, 0.55) == (2, False)  # ... a return above it is (then the bump's own start)


def test_flank_level_is_the_null_quantile_of_e():
    from lerobot_fork.core.auto import divergence, pair_components

    pairs = planted_task(np.random.default_rng(5), pairs=10, noise=0.03)
    successes = [(p[0], p[1]) for p in pairs]
    cfg = AutoConfig()
    cal = calibrate(successes, [0, 1, 2], [], cfg)
    partner = cal.extra["partners"]
    null_e = np.concatenate([
        divergence(pair_components(successes[partner[k]][0], successes[partner[k]][1], successes[k][0],
                                   successes[k][1], cal.obs_scale, cal.act_scale, np.array([0, 1, 2]),
                                   np.zeros(0, np.int64), cfg.action_eps, cfg.tolerance, cfg.discrete_tolerance,
                                   cfg.start_frames)[0], cal.unit, cfg.smooth_width)
        for k in range(len(successes))])
    assert cal.flank_level == pytest.approx(np.quantile(null_e, cfg.flank))
    assert calibrate(successes, [0, 1, 2], [], AutoConfig(flank=0.0)).flank_level == np.inf
    for bad in (1.0, -0.1):
        with pytest.raises(ForkError, match="flank"):
            AutoConfig(flank=bad)


def test_auto_without_its_flank_keeps_the_hash_recorded_before_it():
    # flank was added in session 25 (default 0.75); at 0 it is the detector from before, with that one's hash
    # (the golden file's auto and auto_latent hashes at f9035b3, recorded beside datasets curated before it)
    assert AutoConfig(flank=0.0).hash() == "f2c483ef4ebd"
    assert AutoConfig(phase_bins=20, flank=0.0).hash() == "dbdb04407285"
    assert get_preset("auto").flank == 0.75 and get_preset("auto_latent").flank == 0.6
    assert AutoConfig().hash() != AutoConfig(flank=0.0).hash()


def test_rejoin_frames_follow_the_success_length():
    pairs = planted_task(np.random.default_rng(5), pairs=10, noise=0.03)
    successes = [(p[0], p[1]) for p in pairs]
    cal = calibrate(successes, [0, 1, 2], [], AutoConfig(rejoin=0.1))
    assert cal.rejoin_frames == max(1, round(0.1 * np.median([len(o) for o, _ in successes])))
    assert calibrate(successes, [0, 1, 2], [], AutoConfig(rejoin=0.0)).rejoin_frames == 0
    with pytest.raises(ForkError, match="rejoin"):
        AutoConfig(rejoin=1.0)


def test_calibration_height_bounds_the_null_alarm_rate():
    pairs = planted_task(np.random.default_rng(5), pairs=14, noise=0.03)
    for fa in (0.1, 0.2, 0.4):
        cal = calibrate([(p[0], p[1]) for p in pairs], [0, 1, 2], [], AutoConfig(false_alarm=fa))
        assert cal.null_alarm_rate <= fa and cal.height >= 1.0


def test_paper_preset_is_bit_identical_to_before_the_auto_detector():
    # golden file written by the code of commit 014c0a1 (scripts/dev/paper_golden.py)
    import sys

    sys.path.insert(0, str(Path(__file__).parents[2] / "scripts" / "dev"))
    from paper_golden import paper_forks

    golden = json.loads((Path(__file__).parent / "data" / "paper_sample_golden.json").read_text())
    assert paper_forks() == golden
