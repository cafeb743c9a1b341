import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.curation.roles import column_roles, infer_discrete_columns, infer_quaternion_blocks
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import write_plain_lerobot_dataset


@pytest.mark.parametrize("names, starts", [
    (["x", "eef_quat_w", "eef_quat_x", "eef_quat_y", "eef_quat_z"], [1]),
    (["qx", "qy", "qz", "qw", "x"], [0]),
    (["base.qw", "base.qx", "base.qy", "base.qz", "arm.qx", "arm.qy", "arm.qz", "arm.qw"], [0, 4]),
    (["x", "y", "z", "w"], []),  # a position and a weight, not a quaternion
    (["a_quat_0", "a_quat_1", "b_quat_0", "b_quat_1"], []),  # two prefixes
    (["qx", "qy", "qz", "qx"], []),
])
def test_quaternion_blocks_from_names(names, starts):
    assert infer_quaternion_blocks(names, ["s"], {"s": {"shape": [len(names)]}}) == starts


def test_discrete_columns_from_values():
    rng = np.random.default_rng(0)
    values = np.stack([rng.normal(size=50), rng.choice([-1.0, 1.0], 50), rng.choice([0.0, 0.5, 1.0], 50),
                       rng.choice([0.0, 1.0, 2.0, 3.0], 50)], axis=1)
    assert infer_discrete_columns(values) == [1, 2]


@pytest.fixture(scope="module")
def quat_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("roles") / "ds"
    write_plain_lerobot_dataset(root, pairs=1, state_names=["x", "y", "opening"])
    return LeRobotDataset("local/plain", root=root, video_backend="pyav")


def test_roles_of_a_plain_dataset(quat_dataset):
    roles = column_roles(quat_dataset)
    assert roles.state_keys == ("observation.state", "observation.environment_state")
    assert roles.state_names == ("x", "y", "opening", "object_x", "object_y")
    assert roles.quaternion_starts == () and roles.discrete_action_columns == (2,)  # the gripper command
    assert roles.continuous_action_columns == (0, 1) and roles.position_columns == (0, 1, 2, 3, 4)
    assert roles.source["discrete_actions"].startswith("values")
    assert roles.refs(roles.discrete_action_columns, "action") == ["action:2"]


def test_overrides_and_their_errors(quat_dataset):
    roles = column_roles(quat_dataset, state_keys=["observation.state"], quaternion_columns=[],
                         discrete_action_columns=["action:1"])
    assert roles.state_names == ("x", "y", "opening") and roles.discrete_action_columns == (1,)
    assert roles.source == {"quaternions": "override", "discrete_actions": "override"}
    with pytest.raises(ForkError, match="quaternion block at column 1 runs past"):
        column_roles(quat_dataset, state_keys=["observation.state"], quaternion_columns=["observation.state:1"])
    with pytest.raises(ForkError, match="no such feature"):
        column_roles(quat_dataset, state_keys=["observation.joints"])
    with pytest.raises(ForkError, match="index outside action"):
        column_roles(quat_dataset, discrete_action_columns=["action:7"])


def test_docstring_examples():
    import doctest

    from lerobot_fork.curation import roles

    result = doctest.testmod(roles)
    assert result.attempted >= 5 and result.failed == 0
