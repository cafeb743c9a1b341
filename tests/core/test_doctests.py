import doctest
import importlib

import pytest

MODULES = ["lerobot_fork.core.mine", "lerobot_fork.core.onset", "lerobot_fork.core.action_onset",
           "lerobot_fork.core.quaternions", "lerobot_fork.core.pairing", "lerobot_fork.core.splits", "lerobot_fork.core.rules"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0


def test_core_imports_no_io_or_framework():
    import subprocess
    import sys

    code = ("import sys, lerobot_fork.core; bad = [m for m in ('torch', 'h5py', 'lerobot', 'robosuite') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
