import numpy as np
import pytest

from lerobot_fork.errors import ForkError
from lerobot_fork.latent.synthetic_images import render_scene, visual_pair, write_visual_pairs


def test_render_scene_draws_agent_object_and_goal():
    img = render_scene(np.array([0.25, 0.25]), np.array([0.75, 0.25]), np.array([0.5, 0.75]), 32)
    assert img.shape == (32, 32, 3) and img.dtype == np.uint8
    assert np.unravel_index(img[..., 0].argmax(), (32, 32)) in {(7, 7), (7, 8), (8, 7), (8, 8)}  # row = y
    assert img[8, 24, 1] > 200 and img[24, 16, 2] > img[8, 8, 2]


def test_the_failure_follows_the_success_until_its_fork():
    success, failure, fork = visual_pair(np.random.default_rng(0), steps=60, fork=25)
    np.testing.assert_array_equal(success["agent"][0], failure["agent"][0])
    before = np.abs(success["action"][:fork] - failure["action"][:fork]).max()
    after = np.abs(success["action"][fork:] - failure["action"][fork:]).mean()
    assert before < 0.3 < after  # noise only before; turned away after
    assert np.linalg.norm(success["object"][-1] - failure["object"][-1]) > 0.3  # tossed away


def test_forks_must_match_the_pairs(tmp_path):
    with pytest.raises(ForkError, match="2 pairs but 1 forks"):
        write_visual_pairs(tmp_path / "x", 2, forks=[10])
