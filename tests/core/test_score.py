import math

import numpy as np

from lerobot_fork.core.score import fork_score, smooth


def _sig(z):
    return 1 / (1 + math.exp(-z))


def test_eq1_hand_worked():
    d_o = np.array([1.0, 2.0, 3.0])
    d_a = np.array([2.0, 1.0, 4.0])
    d_p = np.array([0.0, 1.0, 3.0])
    # sigma_o = 2; m_+ = 1; mad_+ = median(|0-1|, 0, 2) = 1
    want = [2 * math.exp(-0.5) * _sig(-1), 1 * math.exp(-1) * _sig(0), 4 * math.exp(-1.5) * _sig(2)]
    np.testing.assert_allclose(fork_score(d_o, d_a, d_p, True, True, True), want)


def test_terms_switch_off():
    d_o = np.array([1.0, 2.0, 3.0])
    d_a = np.array([2.0, 1.0, 4.0])
    d_p = np.array([0.0, 1.0, 3.0])
    np.testing.assert_allclose(fork_score(d_o, d_a, d_p, True, False, False), d_a)
    np.testing.assert_allclose(fork_score(d_o, d_a, d_p, False, True, False), np.exp(-d_o / 2))
    np.testing.assert_allclose(fork_score(d_o, d_a, d_p, False, False, True), [_sig(-1), 0.5, _sig(2)])


def test_degenerate_scales_take_their_limits():
    d_o = np.array([0.0, 0.0, 0.0, 5.0])  # median 0
    d_a = np.ones(4)
    d_p = np.array([1.0, 1.0, 1.0, 2.0])  # mad 0, median 1
    r = fork_score(d_o, d_a, d_p, True, True, True)
    assert np.isfinite(r).all()
    np.testing.assert_allclose(r, [0.5, 0.5, 0.5, 0.0])  # d_o > sigma_o = 0 zeroes the last one


def test_extreme_future_does_not_overflow():
    d_p = np.array([0.0, 1.0, 2.0, 1e6])
    r = fork_score(np.ones(4), np.ones(4), d_p, True, True, True)
    assert np.isfinite(r).all() and r[-1] > 0


def test_smooth_width5_shrinking_edges():
    x = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 10.0])
    np.testing.assert_allclose(smooth(x, 5), [5 / 3, 5 / 4, 1.0, 2.0, 10 / 4, 10 / 3])
    np.testing.assert_allclose(smooth(x, 1), x)
