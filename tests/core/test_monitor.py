"""The runtime monitor's core: streaming equals offline, the conformal threshold holds its false-alarm rate on
held-out successes, a planted divergence alarms soon after the fork, a replayed library episode never does."""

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
    streamed = [monitor.step(obs[t], act[t]) for t in range(len(obs))]
    scores = np.array([s for s, _ in streamed])
    full = episode_scores(lib, obs, act)
    assert np.array_equal(scores, full["score"])  # bit for bit
    for t in (1, 7, len(obs) // 2, len(obs) - 1):
        prefix = episode_scores(lib, obs[:t], act[:t])
        assert np.array_equal(prefix["score"], full["score"][:t]) and np.array_equal(prefix["e"], full["e"][:t])
        assert np.array_equal(prefix["aligned"], full["aligned"][:t])
    alarms = [a for _, a in streamed]
    assert (alarms.index(True) if True in alarms else None) == full["alarm"] == monitor.alarmed_at


def test_conformal_threshold_holds_its_false_alarm_rate_on_held_out_successes(task):
    """Split conformal with n calibration attempts: a new success alarms with probability <= alpha; over a
    calibration draw its alarm rate is Beta(n + 1 - rank, rank), so m test successes alarm BetaBinomial(m, n + 1 -
    rank, rank) times (binomial(m, alpha) once n is large): the count stays below that law's 99.5 % quantile."""
    n, m = len(task["calibration"]), len(task["test"])
    for alpha in (0.1, 0.2):
        lib = calibrate_threshold(task["library"], task["calibration"], alpha=alpha)
        alarms = sum(episode_scores(lib, o, a)["alarm"] is not None for o, a in task["test"])
        rank = math.ceil((n + 1) * (1 - alpha))
        assert alarms <= stats.betabinom.ppf(0.995, m, n + 1 - rank, rank), (alpha, alarms)
        assert lib.threshold_info["calibration_attempts"] == n and math.isfinite(lib.threshold)
        assert lib.threshold_info["calibration_alarm_rate"] <= alpha


def test_a_planted_divergence_alarms_within_a_bounded_number_of_steps(task):
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    delays = []
    for obs, act, fork in task["failures"]:
        alarm = episode_scores(lib, obs, act)["alarm"]
        assert alarm is not None, fork
        delays.append(alarm - fork)
    assert max(delays) <= 10, delays
    assert np.median(delays) >= -2, delays  # not before the fork (the shared path is on the library's)


def test_a_replayed_library_episode_never_alarms(task):
    lib = calibrate_threshold(task["library"], task["calibration"], alpha=0.1)
    for k in (0, 5, 19):
        n = int(lib.lengths[k])
        obs = lib.obs[k, :n] * lib.calibration.obs_scale
        act = lib.act[k, :n].copy()
        act[:, lib.dir_cols] *= lib.calibration.act_scale[lib.dir_cols]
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
    assert load_library(tmp_path / "lib").config.step_cap == 3.0
    meta = json.loads((tmp_path / "lib" / "library.json").read_text())
    del meta["config"]["step_cap"]
    (tmp_path / "lib" / "library.json").write_text(json.dumps(meta))
    assert load_library(tmp_path / "lib").config.step_cap == math.inf
