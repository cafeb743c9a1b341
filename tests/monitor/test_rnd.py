import numpy as np

from lerobot_fork.monitor.rnd import RNDConfig, RNDScorer


def test_rnd_error_is_small_on_the_frames_it_was_fit_on_and_large_far_from_them():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 100)[:, None]
    episodes = [np.hstack([t, np.sin(3 * t), 0.1 * rng.normal(size=(100, 1))]) for _ in range(8)]
    cfg = RNDConfig(steps=800, seed=1)
    rnd = RNDScorer.fit(episodes, cfg)
    inside = rnd.score(episodes[0])
    far = episodes[0].copy()
    far[:, 1] += 3.0  # three units away in a column whose spread is ~0.3
    assert np.median(rnd.score(far)) > 10 * np.median(inside)
    again = RNDScorer.fit(episodes, cfg)  # same seed, same scorer
    np.testing.assert_array_equal(again.score(far), rnd.score(far))
