import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lerobot_fork.core import MinerConfig, get_preset, mine_pair, mine_pairs
from lerobot_fork.core.synthetic import planted_pair
from lerobot_fork.errors import ForkError

# The paper's rule selects the *earliest* top-quintile candidate, and d_a(i) already sees a divergence H - 1
# frames before it happens (its chunk a_{i:i+H} looks ahead), so its forks come early, by about a chunk, and
# on a few pairs far too early (hypothesis finds pairs whose fork lands at frame 1: small pre-fork mismatches
# reach the top score quintile). It is never late by more than half the smoothing window plus two frames
# (the state drift starts one frame after the action change; hypothesis found a 3-frame late pair); the
# typical (median) error is within 2 frames for both alignments.
EARLY, LATE = 8 + 1, 5 // 2 + 2


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    ts=st.integers(90, 160),
    fork_frac=st.floats(0.3, 0.7),
    length_ratio=st.floats(0.75, 1.3),
    warp=st.floats(-0.05, 0.05),
    noise=st.floats(0.0, 0.02),
)
def test_planted_fork_time_alignment(seed, ts, fork_frac, length_ratio, warp, noise):
    rng = np.random.default_rng(seed)
    obs_s, act_s, obs_f, act_f, f_fork = planted_pair(rng, ts, int(fork_frac * ts), int(ts * length_ratio),
                                                      noise=noise, warp=warp, jump=3.0)
    res = mine_pair(obs_s, act_s, obs_f, act_f, MinerConfig(align="time"))
    assert res.tau_f - f_fork <= LATE, (res.tau_f, f_fork)
    assert res.keep_len == max(12, res.tau_f)


@pytest.mark.parametrize("align,warp", [("time", 0.05), ("dtw", 0.05), ("dtw", 0.25)])
def test_planted_fork_median_error_within_two_steps(align, warp):
    errors = []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        ts = int(rng.integers(90, 161))
        pair = planted_pair(rng, ts, int(rng.uniform(0.3, 0.7) * ts), int(ts * rng.uniform(0.75, 1.3)),
                            noise=rng.uniform(0, 0.02), warp=rng.uniform(-warp, warp), jump=3.0)
        errors.append(mine_pair(*pair[:4], MinerConfig(align=align)).tau_f - pair[4])
    errors = np.abs(errors)
    assert np.median(errors) <= 2, np.median(errors)
    assert np.mean(errors <= EARLY) >= 0.9


def test_result_fields_are_consistent():
    rng = np.random.default_rng(3)
    obs_s, act_s, obs_f, act_f, _ = planted_pair(rng, 120, 60, 100)
    r = mine_pair(obs_s, act_s, obs_f, act_f, pair_id="p7")
    n = len(r.d_o)
    assert r.pair_id == "p7" and r.ts == 120 and r.tf == 100
    assert all(len(x) == n for x in (r.d_a, r.d_plus, r.score_raw, r.score, r.candidates))
    assert len(r.jmap) == 120 and r.tau_f == r.jmap[r.tau_s]
    assert r.fallback == (not r.candidates.any())
    assert r.diverged and 0 < r.fork_time < 1


def test_batch_equals_single():
    rng = np.random.default_rng(4)
    pairs = [planted_pair(rng, int(rng.integers(80, 140)), 50, int(rng.integers(80, 140)))[:4] for _ in range(6)]
    for align in ("time", "dtw"):
        cfg = MinerConfig(align=align)
        batch = mine_pairs(pairs, cfg)
        for k, p in enumerate(pairs):
            single = mine_pair(*p, cfg)
            assert (batch[k].tau_s, batch[k].tau_f, batch[k].keep_len) == (single.tau_s, single.tau_f, single.keep_len)
            np.testing.assert_array_equal(batch[k].score, single.score)
            np.testing.assert_array_equal(batch.keep_len[k], single.keep_len)


def test_identical_attempts_give_no_divergence_and_no_nan():
    rng = np.random.default_rng(5)
    obs = rng.normal(size=(50, 4))
    act = rng.normal(size=(50, 2))
    r = mine_pair(obs, act, obs.copy(), act.copy())
    # every score is 0, so every index passes the gates and the earliest, 0, is chosen
    assert not r.diverged and np.isfinite(r.score).all()
    assert r.tau_f == 0 and r.keep_len == 12


def test_constant_series_does_not_nan():
    obs = np.ones((40, 3))
    act_s = np.zeros((40, 2))
    act_f = np.zeros((40, 2))
    act_f[25:] = 1.0
    r = mine_pair(obs, act_s, obs.copy(), act_f)
    assert np.isfinite(r.score_raw).all() and r.diverged
    # all d_o and d_+ are 0: sigma_o = mad_+ = 0 limits; the action chunks first differ at i = 25 - H + 1
    assert 18 <= r.tau_f <= 25


def test_too_short_pair_is_an_error_naming_the_pair():
    with pytest.raises(ForkError, match=r"pair 9: the failure has 19 frames.*20"):
        mine_pair(np.zeros((30, 2)), np.zeros((30, 1)), np.zeros((19, 2)), np.zeros((19, 1)), pair_id=9)


def test_nan_is_an_error_naming_the_pair_and_frame():
    obs = np.zeros((30, 2))
    bad = obs.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ForkError, match=r"pair 3: obs_f holds NaN or inf at frame 7"):
        mine_pairs([(obs, np.zeros((30, 1)), obs, np.zeros((30, 1))), (obs, np.zeros((30, 1)), bad, np.zeros((30, 1)))],
                   pair_ids=[2, 3])
    with pytest.raises(ForkError, match="act_s"):
        mine_pair(obs, np.full((30, 1), np.inf), obs, np.zeros((30, 1)))


def test_dimension_mismatch_is_an_error():
    with pytest.raises(ForkError, match="dimensions"):
        mine_pair(np.zeros((30, 2)), np.zeros((30, 1)), np.zeros((30, 3)), np.zeros((30, 1)))
    with pytest.raises(ForkError, match="lengths differ"):
        mine_pair(np.zeros((30, 2)), np.zeros((29, 1)), np.zeros((30, 2)), np.zeros((30, 1)))


def test_min_prefix_and_presets_change_the_result():
    rng = np.random.default_rng(6)
    obs_s, act_s, obs_f, act_f, f_fork = planted_pair(rng, 120, 40, 120, jump=3.0)
    r = mine_pair(obs_s, act_s, obs_f, act_f, MinerConfig(min_prefix=60))
    assert r.tau_f < 60 and r.keep_len == 60
    assert mine_pair(obs_s, act_s, obs_f, act_f, MinerConfig(min_prefix=0)).keep_len == r.tau_f
    fo = mine_pair(obs_s, act_s, obs_f, act_f, get_preset("future24"))
    assert len(fo.d_o) == len(r.d_o) - 12


def test_packed_equals_list_and_checks_its_input():
    from lerobot_fork.core import mine_packed

    rng = np.random.default_rng(8)
    pairs = [planted_pair(rng, 100, 50, 90)[:4] for _ in range(3)]
    packed = [np.concatenate([p[r] for p in pairs]) for r in range(4)]
    a = mine_packed(*packed, [100] * 3, [90] * 3, pair_ids=["a", "b", "c"])
    b = mine_pairs(pairs)
    assert a.tau_f.tolist() == b.tau_f.tolist() and a[2].pair_id == "c"
    with pytest.raises(ForkError, match="packed arrays"):
        mine_packed(*packed, [100] * 3, [91] * 3)
    with pytest.raises(ForkError, match="pair 1: 100 success / 15 failure"):
        mine_packed(packed[0], packed[1], packed[2][:230], packed[3][:230], [100] * 3, [90, 15, 125])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), align=st.sampled_from(["time", "dtw"]), noise=st.floats(0.0, 0.02))
def test_planted_forks_of_a_batch_are_not_early_as_a_rule(seed, align, noise):
    # single forks can land far too early (above); over a batch of 9 pairs the median is within a chunk and a
    # smoothing half-width before the planted fork, so a miner that answers 0 (or always early) fails here
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(9):
        ts = int(rng.integers(90, 161))
        pair = planted_pair(rng, ts, int(rng.uniform(0.3, 0.7) * ts), int(ts * rng.uniform(0.75, 1.3)),
                            noise=noise, warp=rng.uniform(-0.05, 0.05), jump=3.0)
        errors.append(mine_pair(*pair[:4], MinerConfig(align=align)).tau_f - pair[4])
    assert np.median(errors) >= -EARLY, errors
