"""Tiny image datasets built by the tests (offline, seeded): pairs with a planted visual fork."""

import shutil

import pytest

from lerobot_fork.latent.synthetic_images import write_visual_pairs

STEPS = 64
FORKS = (24, 34)


@pytest.fixture(scope="session")
def visual_pairs_root(tmp_path_factory):
    """A read-only template: 2 pairs (episodes 0/1 and 2/3), 32x32 images, the object only in the images."""
    root = tmp_path_factory.mktemp("template") / "visual_pairs"
    _, pairs = write_visual_pairs(root, len(FORKS), steps=STEPS, image_size=32, seed=3, object_state=False,
                                  forks=FORKS)
    return root, pairs


@pytest.fixture
def visual_dataset(visual_pairs_root, tmp_path):
    """A private copy of the template (the latent cache writes beside it); copy2 keeps mtimes."""
    template, pairs = visual_pairs_root
    root = tmp_path / "visual_pairs"
    shutil.copytree(template, root)
    return root, pairs
