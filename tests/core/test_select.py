import numpy as np

from lerobot_fork.core.select import ARGMAX, ARGMAX_CANDIDATE, EARLIEST, candidate_mask, select_fork


def test_gates_and_earliest():
    score = np.array([0.0, 1.0, 9.0, 8.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    d_o = np.array([0, 0, 5, 0, 0, 1, 1, 1, 1, 1], float)
    d_p = np.array([0, 0, 9, 9, 9, 0, 0, 0, 0, 0], float)
    mask = candidate_mask(score, d_o, d_p, 0.8, 0.6, 0.7)
    # top quintile: score >= quantile(0.8) = 8.2 -> {2, 4}; d_o <= p60 (= 1.0) drops 2; d_+ >= p70 (= 2.7) keeps 4
    assert mask.tolist() == [i == 4 for i in range(10)]
    assert select_fork(score, mask, EARLIEST) == (4, False)


def test_fallback_to_argmax_when_empty():
    score = np.array([1.0, 3.0, 2.0, 0.0])
    mask = np.zeros(4, bool)
    assert select_fork(score, mask, EARLIEST) == (1, True)
    assert select_fork(score, mask, ARGMAX_CANDIDATE) == (1, True)


def test_argmax_candidate_and_plain_argmax():
    score = np.array([5.0, 1.0, 3.0, 9.0])
    mask = np.array([False, True, True, False])
    assert select_fork(score, mask, EARLIEST) == (1, False)
    assert select_fork(score, mask, ARGMAX_CANDIDATE) == (2, False)
    assert select_fork(score, mask, ARGMAX) == (3, False)


def test_gate_off():
    score = np.arange(10.0)
    mask = candidate_mask(score, np.arange(10.0), np.zeros(10), -1.0, -1.0, -1.0)
    assert mask.all()
