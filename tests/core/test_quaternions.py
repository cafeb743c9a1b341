import numpy as np

from lerobot_fork.core.quaternions import continuous_quaternions


def test_flips_are_undone_and_other_columns_untouched():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4)).cumsum(0) * 0.01 + np.array([1.0, 0, 0, 0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    signs = np.where(rng.random(50) < 0.3, -1.0, 1.0)
    signs[0] = 1.0
    x = np.concatenate([rng.normal(size=(50, 2)), q * signs[:, None], rng.normal(size=(50, 1))], 1)
    y = continuous_quaternions(x, [2])
    np.testing.assert_allclose(y[:, 2:6], q)
    np.testing.assert_array_equal(y[:, [0, 1, 6]], x[:, [0, 1, 6]])
    assert (np.einsum("ij,ij->i", y[1:, 2:6], y[:-1, 2:6]) >= 0).all()


def test_no_blocks_is_a_copy():
    x = np.arange(12.0).reshape(3, 4)
    y = continuous_quaternions(x, [])
    np.testing.assert_array_equal(x, y)
    assert y is not x
