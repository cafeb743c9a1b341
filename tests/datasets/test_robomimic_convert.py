import hashlib

import numpy as np
import pytest
from lerobot.utils.constants import ACTION, DONE, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE, REWARD

from lerobot_fork.datasets.robomimic_convert import convert_robomimic
from lerobot_fork.datasets.sidecar import episode_table, read_sidecar
from lerobot_fork.datasets.synthetic_robomimic import ENV_ARGS
from lerobot_fork.errors import ForkError


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_round_trip_through_lerobot(make_robomimic, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    path, demos = make_robomimic(2, cameras=("agentview_image",))
    before = digest(path)
    root = convert_robomimic(path, "local/can", tmp_path / "can")
    assert digest(path) == before  # the input is only read

    dataset = LeRobotDataset("local/can", root=root)
    assert dataset.fps == 20
    assert dataset.num_episodes == 4
    assert dataset.meta.total_frames == sum(len(d["actions"]) for d in demos.values())
    keys = ["episode_index", OBS_STATE, OBS_ENV_STATE, ACTION, REWARD, DONE]
    columns = dataset.hf_dataset.select_columns(keys).with_format("numpy")[:]  # {key: [N, ...]}
    for episode, name in enumerate(demos):
        demo = demos[name]
        rows = np.flatnonzero(columns["episode_index"] == episode)
        state = np.concatenate(
            [demo["obs/robot0_eef_pos"], demo["obs/robot0_eef_quat"], demo["obs/robot0_gripper_qpos"]], 1
        )
        np.testing.assert_array_equal(columns[OBS_STATE][rows], state.astype(np.float32))
        np.testing.assert_array_equal(columns[OBS_ENV_STATE][rows], demo["obs/object"].astype(np.float32))
        np.testing.assert_array_equal(columns[ACTION][rows], demo["actions"].astype(np.float32))
        np.testing.assert_array_equal(columns[REWARD][rows], demo["rewards"].astype(np.float32))
        np.testing.assert_array_equal(columns[DONE][rows], demo["dones"] != 0)
    last = dataset[dataset.num_frames - 1]
    image = (last[f"{OBS_IMAGES}.agentview"].numpy() * 255).round().astype(np.uint8).transpose(1, 2, 0)
    np.testing.assert_array_equal(image, demos["demo_3"]["obs/agentview_image"][-1])
    assert last["task"] == "Pick up the can and place it in its bin."


def test_sidecar_survives_reload(make_robomimic, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    path, demos = make_robomimic(2)
    root = convert_robomimic(path, "local/can", tmp_path / "can")
    LeRobotDataset("local/can", root=root)  # loading does not drop or rewrite it
    sidecar = read_sidecar(root)
    assert sidecar["source"]["sha256"] == digest(path)
    assert sidecar["source"]["env_args"] == ENV_ARGS
    assert sidecar["source"]["adapter"] == "robomimic_can_paired"
    table = episode_table(root)
    assert [e["source_demo"] for e in table] == list(demos)
    assert [e["success"] for e in table] == [True, False, True, False]
    assert [e["pair_id"] for e in table] == [0, 0, 1, 1]  # same initial state within a pair
    assert [e["masks"] for e in table] == [["train"], ["train"], ["valid"], ["valid"]]
    assert table[2]["init_state"] == demos["demo_2"]["states"][0].tolist()
    assert table[2]["model_file"] == demos["demo_2"]["attrs"]["model_file"]


def test_generator_pair_ids_win_over_inferred_ones(make_robomimic, tmp_path):
    def mark(demos):
        for k, name in enumerate(demos):
            demos[name]["attrs"]["lerobot_fork_pair_id"] = np.int64(5 - k // 2)

    path, _ = make_robomimic(2, edit=mark)
    root = convert_robomimic(path, "local/can", tmp_path / "can")
    assert [e["pair_id"] for e in episode_table(root)] == [5, 5, 4, 4]


def test_state_keys_and_no_cameras(make_robomimic, tmp_path):
    import json

    path, _ = make_robomimic(1, cameras=("agentview_image",))
    root = convert_robomimic(path, "local/can", tmp_path / "can", state_keys=["robot0_joint_pos"], cameras=[])
    features = json.loads((root / "meta" / "info.json").read_text())["features"]
    assert features[OBS_STATE]["shape"] == [7]
    assert not any(k.startswith(OBS_IMAGES) for k in features)


BAD_INPUTS = {
    "missing obs key": lambda d: d["demo_3"].pop("obs/object"),
    "nan": lambda d: d["demo_3"]["actions"].__setitem__((4, 1), np.nan),
    "too short": lambda d: (
        [d["demo_3"].__setitem__(k, v[:10]) for k, v in list(d["demo_3"].items()) if k != "attrs"]
        and d["demo_3"]["attrs"].update(num_samples=10)
    ),
    "dimension mismatch": lambda d: d["demo_3"].__setitem__("obs/object", d["demo_3"]["obs/object"][:, :3]),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_leaves_no_output(make_robomimic, tmp_path, case):
    path, _ = make_robomimic(2, edit=BAD_INPUTS[case])
    before = digest(path)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(ForkError) as err:
        convert_robomimic(path, "local/can", out / "can")
    assert err.value.episode == "demo_3"  # the last demo: the first three were already written
    assert list(out.iterdir()) == []
    assert digest(path) == before


def test_existing_output_is_refused(make_robomimic, tmp_path):
    path, _ = make_robomimic(1)
    root = convert_robomimic(path, "local/can", tmp_path / "can")
    with pytest.raises(ForkError, match="output exists"):
        convert_robomimic(path, "local/can", root)
    convert_robomimic(path, "local/can", root, overwrite=True)
    assert len(episode_table(root)) == 2


def test_input_inside_the_output_is_refused(make_robomimic, tmp_path):
    path, _ = make_robomimic(1)
    with pytest.raises(ForkError, match="inside the output"):
        convert_robomimic(path, "local/can", tmp_path, overwrite=True)
    assert path.is_file()
