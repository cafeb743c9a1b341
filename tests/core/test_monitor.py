"""The runtime monitor's core: streaming equals offline, the conformal thresholds hold their false-alarm rate on
held-out successes, a planted divergence alarms soon after the fork, a planted stall through the stall term, a
replayed library episode never does."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from lerobot_fork.core.monitor import (
    Monitor,
    MonitorConfig,
    build_library,
    calibrate_threshold,
    conformal_threshold,
    dwell_scale,
    episode_scores,
)
from lerobot_fork.core.synthetic import planted_task
from lerobot_fork.errors import ForkError

DIR_COLS = (0, 1, 2)  # planted actions: three continuous columns


@pytest.fixture(scope="module")
def task():
    """One planted task: 100 pairs; 20 successes (and 20 failures' pre-fork prefixes) form the library, 30 more
    successes calibrate, 50 are a test set, and the failures of the last 30 pairs are the failing attempts."""
    rng = np.random.default_rng(7)
    pairs = planted_task(rng, pairs=100, noise=0.02, warp=0.2, start_spread=0.05)
    successes = [(p[0], p[1]) for p in pairs]
    references = successes[:20] + [(p[2][:p[4]], p[3][:p[4]]) for p in pairs[:20]]
    library = build_library(references, [True] * 20 + [False] * 20, DIR_COLS, ())
    return {"library": library, "calibration": successes[20:50], "test": successes[50:100],
            "failures": [(p[2], p[3], p[4]) for p in pairs[70:]]}


def test_streaming_equals_offline_on_every_prefix(task):
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    obs, act, _ = task["failures"][0]
    monitor = Monitor(lib)
    monitor.reset(obs[0])
    streamed, stall = [], []
    for t in range(len(obs)):
        streamed.append(monitor.step(obs[t], act[t]))
        stall.append(monitor.stall)
    scores = np.array([s for s, _ in streamed])
    full = episode_scores(lib, obs, act)
    assert np.array_equal(scores, full["score"])  # bit for bit
    assert np.array_equal(stall, full["stall"]) and full["stall"].max() > 0
    for t in (1, 7, len(obs) // 2, len(obs) - 1):
        prefix = episode_scores(lib, obs[:t], act[:t])
        assert np.array_equal(prefix["score"], full["score"][:t]) and np.array_equal(prefix["e"], full["e"][:t])
        assert np.array_equal(prefix["aligned"], full["aligned"][:t])
        assert np.array_equal(prefix["stall"], full["stall"][:t])
    alarms = [a for _, a in streamed]
    assert (alarms.index(True) if True in alarms else None) == full["alarm"] == monitor.alarmed_at


def test_conformal_threshold_holds_its_false_alarm_rate_on_held_out_successes(task):
    """Split conformal with n calibration attempts: a new success passes a term's threshold at level a with
    probability <= a; over a calibration draw that rate is Beta(n + 1 - rank, rank), so m test successes pass it
    BetaBinomial(m, n + 1 - rank, rank) times: each term's count stays below that law's 99.75 % quantile at a =
    alpha / 2 (S and the stall term d), and the union's alarms are at most their sum."""
    n, m = len(task["calibration"]), len(task["test"])
    for alpha in (0.1, 0.2):
        lib = calibrate_threshold(task["library"], task["calibration"], alpha=alpha)
        results = [episode_scores(lib, o, a) for o, a in task["test"]]
        rank = math.ceil((n + 1) * (1 - alpha / 2))
        bound = stats.betabinom.ppf(0.9975, m, n + 1 - rank, rank)
        over_s = sum(r["score"].max() > lib.threshold for r in results)
        over_d = sum(r["stall"].max() > lib.stall_threshold for r in results)
        alarms = sum(r["alarm"] is not None for r in results)
        assert over_s <= bound and over_d <= bound and alarms <= over_s + over_d, (alpha, over_s, over_d, alarms)
        assert lib.threshold_info["calibration_attempts"] == n and math.isfinite(lib.threshold)
        assert math.isfinite(lib.stall_threshold) and lib.threshold_info["alpha_per_term"] == alpha / 2
        assert lib.threshold_info["calibration_alarm_rate"] <= alpha
    plain = calibrate_threshold(replace(task["library"], dwell_scale=np.zeros(0)), task["calibration"], alpha=0.1)
    assert plain.stall_threshold == math.inf and "alpha_per_term" not in plain.threshold_info  # S alone at alpha


def test_a_planted_divergence_alarms_within_a_bounded_number_of_steps(task):
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    delays = []
    for obs, act, fork in task["failures"]:
        alarm = episode_scores(lib, obs, act)["alarm"]
        assert alarm is not None, fork
        delays.append(alarm - fork)
    assert max(delays) <= 10, delays
    assert np.median(delays) >= -2, delays  # not before the fork (the shared path is on the library's)


def test_a_planted_stall_alarms_through_the_stall_term_alone(task):
    """A held-out success that stops halfway (holds its observation and action for 3 times the longest dwell the
    library's successes show there) stays at zero divergence, as the DTW lets the reference pause: S does not
    alarm, the stall term does, within the hold."""
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    caught = 0
    for obs, act in task["test"][:10]:
        h = len(obs) // 2
        hold = int(3 * lib.dwell_scale.max())
        o = np.concatenate([obs[:h], np.repeat(obs[h:h + 1], hold, 0), obs[h:]])
        a = np.concatenate([act[:h], np.repeat(act[h:h + 1], hold, 0), act[h:]])
        r = episode_scores(lib, o, a)
        assert r["score"][h:h + hold].max() <= lib.threshold  # the divergence CUSUM does not see it
        caught += r["alarm"] is not None and h <= r["alarm"] < h + hold
    assert caught == 10


def test_dwell_scale_is_each_bins_longest_dwell_of_successes_followed_without_themselves(task):
    lib = task["library"]
    scale = dwell_scale(lib)
    assert scale.shape == (lib.config.phase_bins,) and (scale >= 1).all()
    np.testing.assert_array_equal(scale, lib.dwell_scale)
    longest = np.zeros(lib.config.phase_bins)  # the quantile 1: the longest over every success
    for k in np.flatnonzero(lib.is_success):
        r = episode_scores(lib.without(k), *lib.raw(k))
        assert not r["stall"].any()  # the library less k has no stall term yet: its phase only
        np.maximum.at(longest, r["phase_bin"], r["dwell"])
    top = dwell_scale(replace(lib, config=replace(lib.config, dwell_quantile=1.0)))
    visited = longest > 0
    np.testing.assert_array_equal(top[visited], np.maximum(longest[visited], 1.0))
    with pytest.raises(ForkError, match="phase_bins"):
        MonitorConfig(phase_bins=-1)


def test_a_replayed_library_episode_never_alarms(task):
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    for k in (0, 5, 19):
        n = int(lib.lengths[k])
        obs, act = lib.raw(k)
        result = episode_scores(lib, obs, act)
        assert result["refs"][0] == k and result["alarm"] is None
        assert np.allclose(result["e"], 0.0, atol=1e-9)
        assert np.array_equal(result["aligned"][:, 0], np.arange(n))  # follows itself frame by frame


def test_conformal_rank_and_too_few_attempts():
    assert conformal_threshold(np.arange(19.0)[::-1], 0.1) == 17.0  # rank ceil(20 * 0.9) = 18 of 19: 0..18
    assert conformal_threshold(np.arange(99.0), 0.05) == 94.0  # rank ceil(100 * 0.95) = 95 of 99
    with pytest.raises(ForkError, match="at least 19"):
        conformal_threshold(np.arange(10.0), 0.05)
    with pytest.raises(ForkError, match="neighbours"):
        MonitorConfig(neighbours=0)


def test_step_cap_bounds_each_steps_rise_and_inf_is_the_plain_cusum(task):
    obs, act, _ = task["failures"][0]
    capped = episode_scores(task["library"], obs, act)  # the default cap, 2
    e = capped["e"]
    assert e.max() > 3.0  # the planted failure strays far beyond the null after its fork
    assert np.all(np.diff(capped["score"]) <= 1.0 + 1e-12) and capped["score"][0] <= 1.0
    uncapped = episode_scores(replace(task["library"], config=MonitorConfig(step_cap=math.inf)), obs, act)
    np.testing.assert_array_equal(uncapped["e"], e)  # the cap changes the score, not the divergence
    s, plain = 0.0, []
    for v in e:
        s = max(0.0, s + v - 1.0)
        plain.append(s)
    np.testing.assert_allclose(uncapped["score"], plain, rtol=1e-12)
    s, bounded = 0.0, []
    for v in e:
        s = max(0.0, s + min(v, 2.0) - 1.0)
        bounded.append(s)
    np.testing.assert_allclose(capped["score"], bounded, rtol=1e-12)
    with pytest.raises(ForkError, match="step_cap"):
        MonitorConfig(step_cap=1.0)


def test_a_saved_library_keeps_its_cap_and_one_saved_before_the_cap_loads_uncapped(task, tmp_path):
    import json

    from lerobot_fork.monitor.library_io import load_library, save_library

    lib = calibrate_threshold(replace(task["library"], config=MonitorConfig(step_cap=3.0)), task["calibration"],
                              alpha=0.1)
    save_library(lib, tmp_path / "lib")
    loaded = load_library(tmp_path / "lib")
    assert loaded.config.step_cap == 3.0 and loaded.config.phase_bins == lib.config.phase_bins
    np.testing.assert_array_equal(loaded.dwell_scale, lib.dwell_scale)
    assert loaded.stall_threshold == lib.stall_threshold and loaded.has_stall
    meta = json.loads((tmp_path / "lib" / "library.json").read_text())
    del meta["config"]["step_cap"]
    (tmp_path / "lib" / "library.json").write_text(json.dumps(meta))
    assert load_library(tmp_path / "lib").config.step_cap == math.inf


def test_a_library_saved_before_the_stall_term_loads_without_it(task, tmp_path):
    import json

    from lerobot_fork.monitor.library_io import load_library, save_library

    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    save_library(lib, tmp_path / "lib")
    meta = json.loads((tmp_path / "lib" / "library.json").read_text())
    for key in ("phase_bins", "dwell_quantile"):
        del meta["config"][key]
    del meta["stall_threshold"]
    (tmp_path / "lib" / "library.json").write_text(json.dumps(meta))
    arrays = dict(np.load(tmp_path / "lib" / "library.npz"))
    del arrays["dwell_scale"]
    np.savez(tmp_path / "lib" / "library.npz", **arrays)
    old = load_library(tmp_path / "lib")
    assert not old.has_stall and old.config.phase_bins == 0 and old.stall_threshold == math.inf
    obs, act, _ = task["failures"][0]
    r = episode_scores(old, obs, act)
    assert not r["stall"].any()
    over = np.flatnonzero(r["score"] > old.threshold)
    assert r["alarm"] == (int(over[0]) if over.size else None)  # S alone decides


def test_a_library_saved_before_a_detector_knob_loads_it_as_it_was(task, tmp_path):
    # auto's flank (session 25) dates forks; a library's detector config saved before it loads with flank 0, the
    # detector it was saved with, and otherwise as saved
    import json

    from lerobot_fork.core.auto import AutoConfig
    from lerobot_fork.monitor.library_io import load_library, save_library

    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    save_library(lib, tmp_path / "lib")
    assert load_library(tmp_path / "lib").config.detector == lib.config.detector  # saved with it: as saved
    meta = json.loads((tmp_path / "lib" / "library.json").read_text())
    del meta["config"]["detector"]["flank"]
    (tmp_path / "lib" / "library.json").write_text(json.dumps(meta))
    old = load_library(tmp_path / "lib").config.detector
    assert old == lib.config.detector.replace(flank=AutoConfig.added["flank"]) and old.flank == 0.0
