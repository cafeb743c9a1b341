import numpy as np
import pytest

from lerobot_fork.core.align import dtw_map, time_map


def test_time_map_matches_formula():
    for ts, tf in [(10, 10), (10, 20), (20, 7), (2, 5), (1, 3)]:
        jm = time_map(ts, tf)
        want = [round(i * (tf - 1) / (ts - 1)) if ts > 1 else 0 for i in range(ts)]
        assert jm.tolist() == want
        assert jm[0] == 0 and jm[-1] == (tf - 1 if ts > 1 else 0)


def test_dtw_identical_is_identity():
    x = np.random.default_rng(0).normal(size=(40, 3)).cumsum(0)
    assert dtw_map(x, x, 25).tolist() == list(range(40))


def test_dtw_recovers_a_time_warp():
    t = np.linspace(0, 1, 80)
    xs = np.stack([np.sin(4 * t), t], 1)
    warp = t ** 1.5  # failure runs the same path faster at first
    tf_grid = np.linspace(0, 1, 80)
    xf = np.stack([np.sin(4 * warp), warp], 1)
    jm = dtw_map(xs, xf, 25)
    # success time t_i is reached in the failure where warp(u) = t_i, u = t_i ** (2/3)
    want = np.rint(np.interp(t ** (2 / 3), tf_grid, np.arange(80)))
    assert np.abs(jm - want).max() <= 2
    assert (np.diff(jm) >= 0).all()


@pytest.mark.parametrize("ts,tf", [(150, 60), (60, 150), (30, 300)])
def test_dtw_unequal_lengths_beyond_radius(ts, tf):
    rng = np.random.default_rng(1)
    xs, xf = rng.normal(size=(ts, 4)), rng.normal(size=(tf, 4))
    jm = dtw_map(xs, xf, 5)
    assert len(jm) == ts and jm[0] == 0 and jm[-1] <= tf - 1
    assert (np.diff(jm) >= 0).all() and jm.max() < tf


def test_dtw_constant_offset_and_constant_dimension_keep_identity():
    x = np.random.default_rng(2).normal(size=(30, 2)).cumsum(0)
    xs = np.concatenate([x, np.zeros((30, 1))], 1)
    xf = np.concatenate([x, np.full((30, 1), 7.0)], 1)  # a constant offset costs every cell alike
    xs, xf = np.concatenate([xs, np.ones((30, 1))], 1), np.concatenate([xf, np.ones((30, 1))], 1)
    assert dtw_map(xs, xf, 25).tolist() == list(range(30))


def _slope2_brute_force(x, y):
    """Every path of steps (1,1), (1,2), (2,1) from (0, 0) to the end, the cell a (1,2) or (2,1) step passes over
    counted and visited; the cheapest path's map (first visited column per row, then a running maximum)."""
    ts, tf = len(x), len(y)
    cost = ((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)  # [Ts, Tf]
    best = (np.inf, None)

    def walk(i, j, total, cells):
        nonlocal best
        if (i, j) == (ts - 1, tf - 1):
            if total < best[0]:
                best = (total, list(cells))
            return
        for di, dj in ((1, 1), (1, 2), (2, 1)):
            ni, nj = i + di, j + dj
            if ni < ts and nj < tf:
                over = {(1, 1): [], (1, 2): [(ni, nj - 1)], (2, 1): [(ni - 1, nj)]}[di, dj]  # the cell passed over
                add = cost[ni, nj] + sum(cost[c] for c in over)
                walk(ni, nj, total + add, cells + over + [(ni, nj)])

    walk(0, 0, cost[0, 0], [(0, 0)])
    first = np.full(ts, tf, np.int64)
    for i, j in best[1]:
        first[i] = min(first[i], j)
    return np.maximum.accumulate(first)


@pytest.mark.parametrize("seed", range(12))
def test_slope2_dtw_equals_brute_force(seed):
    from lerobot_fork.core.align import zscore_pair

    rng = np.random.default_rng(seed)
    ts, tf = int(rng.integers(4, 8)), int(rng.integers(4, 8))
    if not (ts <= 2 * tf - 1 and tf <= 2 * ts - 1):  # no slope2 path: dtw_map falls back to symmetric
        ts = tf
    obs_s, obs_f = rng.normal(size=(ts, 2)), rng.normal(size=(tf, 2))
    xs, xf = zscore_pair(obs_s, obs_f)
    got = dtw_map(obs_s, obs_f, radius=50, step="slope2")
    np.testing.assert_array_equal(got, _slope2_brute_force(xs, xf))
