"""Quaternion blocks of the mining observations: from the dataset's roles file (no adapter to resolve), else from
the adapter the sidecar names; an adapter that cannot be resolved is a ForkError, never "no quaternion blocks"."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.curation.observations import mining_arrays, quaternion_columns
from lerobot_fork.curation.roles import ROLES_PATH
from lerobot_fork.datasets.adapter_spec import load_adapter_spec
from lerobot_fork.datasets.robomimic_convert import convert_robomimic
from lerobot_fork.datasets.sidecar import SIDECAR_PATH, read_sidecar
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import write_planted_hdf5

BUNDLED = [3, 12, 19]  # robomimic_can_paired: robot0_eef_quat, object[3:7], object[10:14]


@pytest.fixture
def spec_file_dataset(tmp_path):
    """(root, spec path): planted pairs converted with `adapter=<a spec file>` of family "my_can", which declares
    only the eef quaternion (so its blocks differ from the bundled family's)."""
    raw = json.loads(load_adapter_spec("robomimic_can_paired").path.read_text())
    raw.update(family="my_can", quaternions={"robot0_eef_quat": [0]})
    spec = tmp_path / "specs" / "my_can.json"
    spec.parent.mkdir()
    spec.write_text(json.dumps(raw))
    hdf5 = write_planted_hdf5(tmp_path / "planted.hdf5", 2)
    root = convert_robomimic(hdf5, "local/planted", tmp_path / "planted_lerobot", adapter=spec, min_length=15,
                             progress=False)
    return root, spec


def _open(root):
    return LeRobotDataset("local/planted", root=root)


def test_blocks_of_a_spec_file_come_from_the_roles_file(spec_file_dataset):
    root, spec = spec_file_dataset
    sidecar = read_sidecar(root)
    assert sidecar["source"]["adapter"] == "my_can"  # the family inside the file: not resolvable by name
    assert json.loads((root / ROLES_PATH).read_text())["quaternion_columns"] == ["observation.state:3"]
    spec.unlink()  # nothing needs the spec file any more
    ds = _open(root)
    assert quaternion_columns(ds, sidecar) == [3]
    obs, _ = mining_arrays(ds, sidecar, progress=False)
    raw, _ = mining_arrays(ds, sidecar, quaternion_continuity=False, progress=False)
    for e, o in obs.items():
        assert (np.sum(o[1:, 3:7] * o[:-1, 3:7], axis=1) >= 0).all()  # sign-continuous eef quaternion
        np.testing.assert_array_equal(np.abs(o[:, 3:7]), np.abs(raw[e][:, 3:7]))  # only signs change
        np.testing.assert_array_equal(o[:, 7:], raw[e][:, 7:])  # the object's quaternions: not declared


def test_an_adapter_that_cannot_be_resolved_is_an_error(spec_file_dataset, tmp_path):
    root, spec = spec_file_dataset
    (root / ROLES_PATH).unlink()  # as a dataset converted before convert wrote roles files
    sidecar, ds = read_sidecar(root), _open(root)
    with pytest.raises(ForkError, match="unknown adapter family 'my_can'") as err:
        quaternion_columns(ds, sidecar)
    message = str(err.value)
    assert str(root / SIDECAR_PATH) in message and "key source.adapter" in message
    assert "path of the spec file" in message and ROLES_PATH in message
    with pytest.raises(ForkError, match="cannot be resolved"):  # the evaluate-forks path
        mining_arrays(ds, sidecar, progress=False)
    with pytest.raises(ForkError, match="cannot be resolved"):  # and curate
        curate("local/planted", root, "local/out", tmp_path / "out", CurateConfig(), progress=False)
    assert not (tmp_path / "out").exists()
    # what the message says to do: name the spec file
    assert quaternion_columns(ds, {**sidecar, "source": {**sidecar["source"], "adapter": str(spec)}}) == [3]
    spec.unlink()
    with pytest.raises(ForkError, match="adapter spec not found"):
        quaternion_columns(ds, {**sidecar, "source": {**sidecar["source"], "adapter": str(spec)}})


def test_a_bundled_family_without_a_roles_file_resolves(planted_dataset):
    _, root, repo = planted_dataset(2)
    ds = LeRobotDataset(repo, root=root)
    assert quaternion_columns(ds, read_sidecar(root)) == BUNDLED  # from the roles file
    (root / ROLES_PATH).unlink()
    assert quaternion_columns(ds, read_sidecar(root)) == BUNDLED  # from the adapter spec the sidecar names


def test_a_bad_roles_file_is_an_error(planted_dataset):
    _, root, repo = planted_dataset(2)
    roles = json.loads((root / ROLES_PATH).read_text())
    (root / ROLES_PATH).write_text(json.dumps({**roles, "quaternion_columns": ["observation.state:3",
                                                                             "observation.state:5"]}))
    with pytest.raises(ForkError, match=f"{ROLES_PATH}: quaternion blocks at columns 3 and 5 overlap"):
        quaternion_columns(LeRobotDataset(repo, root=root), read_sidecar(root))
