import doctest
import importlib

import pytest

MODULES = ["lerobot_fork.latent.encoders", "lerobot_fork.latent.observation_space"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0
