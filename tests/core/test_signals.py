import numpy as np

from lerobot_fork.core.align import time_map
from lerobot_fork.core.signals import fork_signals, valid_length


def test_hand_worked_signals():
    # 1-D observations, 1-D actions, H = 2, Delta = 1, identity alignment.
    obs_s = np.array([[0.0], [1.0], [2.0], [3.0]])
    obs_f = np.array([[0.0], [1.0], [4.0], [7.0]])
    act_s = np.array([[0.0], [0.0], [0.0], [0.0]])
    act_f = np.array([[0.0], [3.0], [4.0], [0.0]])
    jmap = np.arange(4)
    n = valid_length(jmap, 4, 4, 2, 1)
    assert n == 3  # i + max(H-1, Delta) = i + 1 <= 3
    d_o, d_a, d_p = fork_signals(obs_s, act_s, obs_f, act_f, jmap, n, 2, 1)
    np.testing.assert_allclose(d_o, [0.0, 0.0, 2.0])
    np.testing.assert_allclose(d_a, [3.0, 5.0, 4.0])  # ||(0,3)||, ||(3,4)||, ||(4,0)||
    np.testing.assert_allclose(d_p, [0.0, 2.0, 4.0])


def test_multidimensional_norms_use_the_aligned_index():
    obs_s = np.zeros((5, 2))
    obs_f = np.array([[0, 0], [3, 4], [6, 8], [0, 0], [0, 0]], float)
    act_s = np.zeros((5, 1))
    act_f = np.zeros((5, 1))
    jmap = np.array([0, 2, 2, 3, 4])  # success index 1 compared with failure index 2
    d_o, _, d_p = fork_signals(obs_s, act_s, obs_f, act_f, jmap, 2, 1, 1)
    np.testing.assert_allclose(d_o, [0.0, 10.0])
    np.testing.assert_allclose(d_p, [5.0, 0.0])


def test_valid_range_respects_both_ends():
    # Ts = 30, Tf = 20, H = 8, Delta = 12: j(i) + 12 <= 19 limits the range.
    jmap = time_map(30, 20)
    n = valid_length(jmap, 30, 20, 8, 12)
    assert jmap[n - 1] + 12 <= 19 and (n == 30 - 12 or jmap[n] + 12 > 19)
    assert n - 1 + 12 <= 29
    # chunk longer than the future offset: the chunk bounds the range
    assert valid_length(np.arange(10), 10, 10, 8, 2) == 3
