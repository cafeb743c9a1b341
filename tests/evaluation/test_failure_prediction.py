import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_fork.errors import ForkError
from lerobot_fork.evaluation.failure_prediction import (
    auroc,
    calibrated_threshold,
    detector_metrics,
    elapsed_steps,
    first_alarm,
    length_matched_auroc,
    roc_curve,
    running_mean,
)


def _brute_auroc(f, s):
    return np.mean([1.0 if a > b else 0.5 if a == b else 0.0 for a in f for b in s])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 6), min_size=1, max_size=12), st.lists(st.integers(0, 6), min_size=1, max_size=12))
def test_auroc_is_the_pairwise_probability_with_half_ties(f, s):
    assert auroc(f, s) == pytest.approx(_brute_auroc(f, s))


def test_roc_curve_runs_from_origin_to_one_and_its_area_is_the_auroc():
    rng = np.random.default_rng(0)
    f, s = rng.normal(1, 1, 40), rng.normal(0, 1, 60)
    fpr, tpr = roc_curve(f, s)
    assert (fpr[0], tpr[0], fpr[-1], tpr[-1]) == (0.0, 0.0, 1.0, 1.0)
    assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
    assert np.trapezoid(tpr, fpr) == pytest.approx(auroc(f, s))


def test_running_mean_is_causal_and_exact():
    v = np.array([1.0, 3.0, 5.0, 7.0])
    np.testing.assert_allclose(running_mean(v, 2), [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(running_mean(v, 10), np.cumsum(v) / np.arange(1, 5))
    with pytest.raises(ForkError):
        running_mean(v, 0)


def test_a_length_only_score_is_perfect_on_raw_maxima_and_chance_when_length_matched():
    failures = [elapsed_steps(400) for _ in range(5)]  # failures run to the horizon
    successes = [elapsed_steps(n) for n in (120, 150, 200)]  # successes stop early
    f_max, s_max = [t.max() for t in failures], [t.max() for t in successes]
    assert auroc(f_max, s_max) == 1.0
    assert length_matched_auroc(failures, successes) == 0.5
    # a score that rises on failures only, early, stays separable after matching
    rising = [np.r_[np.zeros(50), np.ones(350)] for _ in range(5)]
    flat = [np.zeros(n) for n in (120, 150, 200)]
    assert length_matched_auroc(rising, flat) == 1.0


def test_detector_metrics_count_alarms_and_detection_times():
    traces = [np.r_[np.zeros(10), np.full(10, 5.0)],  # failure, alarm at 10 of 20
              np.zeros(20),  # failure, missed
              np.zeros(15),  # success, quiet
              np.r_[np.zeros(5), np.full(5, 5.0)]]  # success, false alarm
    failed = [True, True, False, False]
    m = detector_metrics(traces, failed, threshold=1.0, event_steps=[14, None, None, None])
    assert (m["tpr"], m["tnr"], m["balanced_accuracy"]) == (0.5, 0.5, 0.5)
    assert m["detection_fraction_mean"] == 0.5 and m["steps_before_event_median"] == 4.0 and m["events"] == 1
    assert first_alarm(traces[0], 1.0) == 10 and first_alarm(traces[1], 1.0) is None


def test_calibrated_threshold_is_the_conformal_quantile_of_the_maxima():
    traces = [np.array([0.0, float(k)]) for k in range(1, 20)]  # maxima 1..19
    assert calibrated_threshold(traces, 0.05) == 19.0  # ceil(20 * 0.95) = 19th smallest
    with pytest.raises(ForkError):
        calibrated_threshold(traces[:5], 0.05)


def test_a_band_follows_a_score_that_drifts_with_time_and_holds_its_false_alarm_rate():
    from lerobot_fork.evaluation.failure_prediction import band, standardized

    rng = np.random.default_rng(3)

    def success(n=120):  # a score that rises with time on successes too
        return np.linspace(0, 10, n) + rng.normal(0, 1, n)

    b = band([success() for _ in range(80)], alpha=0.1)
    assert b["mean"][-1] > b["mean"][0] + 8  # the band rises with the successes
    fresh = [success() for _ in range(400)]
    rate = np.mean([standardized(t, b).max() > b["tau"] for t in fresh])
    assert rate < 0.1 + 3 * np.sqrt(0.1 * 0.9 / 400) + 0.05  # conformal: <= alpha up to sampling
    early = np.r_[np.linspace(0, 1, 20) + 6.0, np.linspace(1, 10, 100)]  # high early, where successes are low
    assert standardized(early, b)[:20].max() > b["tau"]  # caught early by the band
    assert early.max() < np.max([t.max() for t in fresh])  # a constant threshold on the maximum could not
    # past the band's length its last level holds
    assert standardized(np.zeros(200), b)[150] == standardized(np.zeros(200), b)[119]
