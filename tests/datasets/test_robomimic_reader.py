import dataclasses

import numpy as np
import pytest
from lerobot.utils.constants import ACTION, DONE, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE, REWARD

from lerobot_fork.datasets.adapter_spec import load_adapter_spec
from lerobot_fork.datasets.robomimic_reader import RobomimicReader, pair_ids_by_init_state
from lerobot_fork.errors import ForkError

SPEC = load_adapter_spec("robomimic_can_paired")


def read_all(path, spec=SPEC, **kwargs):
    with RobomimicReader(path, spec, **kwargs) as reader:
        return reader.features, list(reader)


def test_episodes_hold_the_file_arrays(make_robomimic):
    path, demos = make_robomimic(2, cameras=("agentview_image",))
    _, episodes = read_all(path)
    assert [e.demo for e in episodes] == ["demo_0", "demo_1", "demo_2", "demo_3"]
    demo = demos["demo_2"]
    frames = episodes[2].frames
    state = np.concatenate(
        [demo["obs/robot0_eef_pos"], demo["obs/robot0_eef_quat"], demo["obs/robot0_gripper_qpos"]], axis=1
    )
    np.testing.assert_array_equal(frames[OBS_STATE], state.astype(np.float32))
    np.testing.assert_array_equal(frames[OBS_ENV_STATE], demo["obs/object"].astype(np.float32))
    np.testing.assert_array_equal(frames[ACTION], demo["actions"].astype(np.float32))
    np.testing.assert_array_equal(frames[REWARD], demo["rewards"].astype(np.float32))
    np.testing.assert_array_equal(frames[DONE], demo["dones"] != 0)
    np.testing.assert_array_equal(frames[f"{OBS_IMAGES}.agentview"], demo["obs/agentview_image"])
    assert frames[OBS_STATE].dtype == np.float32 and frames[DONE].dtype == bool


def test_features_name_the_source_columns(make_robomimic):
    path, _ = make_robomimic(1)
    features, _ = read_all(path)
    assert list(features) == [OBS_STATE, OBS_ENV_STATE, ACTION, REWARD, DONE]  # no cameras in this file
    state_names = features[OBS_STATE]["names"]
    assert features[OBS_STATE]["shape"] == (9,)
    assert state_names[:3] == ["robot0_eef_pos_0", "robot0_eef_pos_1", "robot0_eef_pos_2"]
    assert state_names[-1] == "robot0_gripper_qpos_1"
    assert features[OBS_ENV_STATE]["shape"] == (14,)
    assert features[ACTION]["names"] == [
        f"actions.{n}" for n in ("dx", "dy", "dz", "dax", "day", "daz", "gripper")
    ]


def test_state_keys_and_cameras_can_be_chosen(make_robomimic):
    path, demos = make_robomimic(1, cameras=("agentview_image", "robot0_eye_in_hand_image"))
    features, episodes = read_all(path, state_keys=["robot0_joint_pos"], cameras=["robot0_eye_in_hand_image"])
    assert features[OBS_STATE]["shape"] == (7,)
    assert [k for k in features if k.startswith(OBS_IMAGES)] == [f"{OBS_IMAGES}.robot0_eye_in_hand"]
    np.testing.assert_array_equal(
        episodes[0].frames[OBS_STATE], demos["demo_0"]["obs/robot0_joint_pos"].astype(np.float32)
    )
    features, _ = read_all(path, cameras=[])
    assert not any(k.startswith(OBS_IMAGES) for k in features)
    features, _ = read_all(path)
    assert {k for k in features if k.startswith(OBS_IMAGES)} == {
        f"{OBS_IMAGES}.agentview",
        f"{OBS_IMAGES}.robot0_eye_in_hand",
    }


def test_record_keeps_label_masks_init_state_and_model(make_robomimic):
    path, demos = make_robomimic(2)
    _, episodes = read_all(path)
    records = [e.record for e in episodes]
    assert [r["success"] for r in records] == [True, False, True, False]  # return > 0
    assert [r["role"] for r in records] == ["success", "failure", "success", "failure"]
    assert [r["masks"] for r in records] == [["train"], ["train"], ["valid"], ["valid"]]
    assert records[1]["init_state"] == demos["demo_1"]["states"][0].tolist()
    assert records[3]["model_file"] == demos["demo_3"]["attrs"]["model_file"]
    assert records[0]["return"] == 1.0 and records[1]["return"] == 0.0
    assert all(r["pair_id"] is None and r["true_fork"] is None for r in records)  # no generator attributes


def test_generator_ground_truth_is_carried(make_robomimic):
    def mark(demos):
        for k, name in enumerate(demos):
            attrs = demos[name]["attrs"]
            attrs["lerobot_fork_pair_id"] = np.int64(10 + k // 2)
            attrs["lerobot_fork_role"] = "success" if k % 2 == 0 else "failure"
            if k % 2:
                attrs["lerobot_fork_true_fork"] = np.int64(7)
                attrs["lerobot_fork_failure_mode"] = "tossed"

    path, _ = make_robomimic(2, edit=mark)
    _, episodes = read_all(path)
    assert [e.record["pair_id"] for e in episodes] == [10, 10, 11, 11]
    assert [e.record["true_fork"] for e in episodes] == [None, 7, None, 7]
    assert episodes[1].record["failure_mode"] == "tossed"


def test_role_contradicting_the_label_is_an_error(make_robomimic):
    path, _ = make_robomimic(1, edit=lambda d: d["demo_1"]["attrs"].update(lerobot_fork_role="success"))
    with pytest.raises(ForkError, match="contradicts") as err:
        read_all(path)
    assert err.value.episode == "demo_1"


def test_mask_and_all_success_rules(make_robomimic):
    path, _ = make_robomimic(2, masks={"succ": ["demo_1"], "fail": ["demo_0", "demo_2", "demo_3"]})
    by_mask = dataclasses.replace(SPEC, success_rule="mask", success_mask="succ")
    assert [e.record["success"] for e in read_all(path, by_mask)[1]] == [False, True, False, False]
    everything = dataclasses.replace(SPEC, success_rule="all_success")
    assert all(e.record["success"] for e in read_all(path, everything)[1])
    missing_mask = dataclasses.replace(SPEC, success_rule="mask", success_mask="good")
    with pytest.raises(ForkError, match="needs mask 'good'"):
        read_all(path, missing_mask)


def test_pairs_are_inferred_from_identical_initial_states():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 5))
    states = [a, c, a + 1e-12, b, b, c + 0.5]
    success = [True, True, False, False, True, False]
    # a: one success + one failure -> pair 0; b: pair 1 (listed failure-first); c has no matching failure
    assert pair_ids_by_init_state([s.tolist() for s in states], success, atol=1e-9) == [
        0,
        None,
        0,
        1,
        1,
        None,
    ]
    # a success matching two failures is ambiguous: left unpaired
    assert pair_ids_by_init_state([a, a, a], [True, False, False], atol=1e-9) == [None, None, None]


# -- bad input: each names the file, the demo and the key --------------------------------------------------


def corrupt_bytes(path):
    blob = bytearray(path.read_bytes())
    blob[: len(blob)] = bytes(len(blob))  # zero everything: not an HDF5 file any more
    path.write_bytes(bytes(blob))


def truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


@pytest.mark.parametrize("damage", [corrupt_bytes, truncate])
def test_corrupt_or_truncated_file(make_robomimic, damage):
    path, _ = make_robomimic(1)
    damage(path)
    with pytest.raises(ForkError, match="cannot open HDF5") as err:
        read_all(path)
    assert err.value.file == path


def drop(key):
    return lambda demos: demos["demo_1"].pop(key)


def set_array(key, make):
    def edit(demos):
        demos["demo_1"][key] = make(demos["demo_1"][key])

    return edit


def with_nan(array):
    array = array.copy()
    array[5, 0] = np.nan
    return array


def with_nan_at_start(array):
    array = array.copy()
    array[0, 2] = np.nan
    return array


def with_inf(array):
    array = array.copy()
    array[3] = np.inf
    return array


BAD_DEMOS = {
    "missing obs key": (drop("obs/object"), "demo_1", "obs/object", "missing key"),
    "missing actions": (drop("actions"), "demo_1", "actions", "missing key"),
    "missing states": (drop("states"), "demo_1", "states", "missing key"),
    "nan in obs": (set_array("obs/robot0_eef_pos", with_nan), "demo_1", "obs/robot0_eef_pos", "NaN/inf"),
    "inf in rewards": (set_array("rewards", with_inf), "demo_1", "rewards", "NaN/inf"),
    "overflow to float32 inf": (set_array("actions", lambda a: a * 1e300), "demo_1", "actions", "NaN/inf"),
    "nan in initial state": (set_array("states", with_nan_at_start), "demo_1", "states", "finite"),
    "obs dims differ": (
        set_array("obs/object", lambda a: a[:, :10]),
        "demo_1",
        "obs/object",
        r"expected \[T, 14\]",
    ),
    "obs frames differ": (
        set_array("obs/robot0_eef_quat", lambda a: a[:-2]),
        "demo_1",
        "obs/robot0_eef_quat",
        "frames, actions have",
    ),
    "reward frames differ": (set_array("rewards", lambda a: a[:-1]), "demo_1", "rewards", "expected shape"),
    "num_samples wrong": (
        lambda d: d["demo_1"]["attrs"].update(num_samples=3),
        "demo_1",
        "attrs/num_samples",
        "says 3 frames",
    ),
    "no model file": (
        lambda d: d["demo_1"]["attrs"].pop("model_file"),
        "demo_1",
        "attrs/model_file",
        "missing attribute",
    ),
}


@pytest.mark.parametrize("case", list(BAD_DEMOS))
def test_bad_demo_names_file_episode_and_key(make_robomimic, case):
    edit, episode, key, message = BAD_DEMOS[case]
    path, _ = make_robomimic(1, edit=edit)
    with pytest.raises(ForkError, match=message) as err:
        read_all(path)
    assert (err.value.file, err.value.episode, err.value.key) == (path, episode, key)
    assert str(path) in str(err.value) and episode in str(err.value) and key in str(err.value)


def test_dimension_mismatch_against_the_spec_on_the_first_demo(make_robomimic):
    path, _ = make_robomimic(1)
    short = dataclasses.replace(SPEC, dims={**SPEC.dims, "object": 10})
    with pytest.raises(ForkError, match="expected 10 columns, found 14") as err:
        read_all(path, short)
    assert (err.value.episode, err.value.key) == ("demo_0", "obs/object")


def test_empty_demo(make_robomimic):
    def empty(demos):
        for key, value in list(demos["demo_1"].items()):
            if key != "attrs":
                demos["demo_1"][key] = value[:0]
        demos["demo_1"]["attrs"]["num_samples"] = 0

    path, _ = make_robomimic(1, edit=empty)
    with pytest.raises(ForkError, match="empty demo") as err:
        read_all(path)
    assert err.value.episode == "demo_1"


def test_demo_shorter_than_the_minimum_length(make_robomimic):
    path, _ = make_robomimic(1, lengths=[30, 19])
    with pytest.raises(ForkError, match="19 frames, fewer than the minimum 20") as err:
        read_all(path)
    assert err.value.episode == "demo_1"
    assert len(read_all(path, min_length=19)[1]) == 2  # the minimum is a parameter


def test_file_level_problems(make_robomimic, tmp_path):
    path, _ = make_robomimic(1, env_args=None)
    with pytest.raises(ForkError, match="missing attribute") as err:
        read_all(path)
    assert err.value.key == "data.attrs/env_args"
    with pytest.raises(ForkError, match="not found"):
        read_all(tmp_path / "nowhere.hdf5")
    path, _ = make_robomimic(1, cameras=())
    with pytest.raises(ForkError, match="camera not in the file") as err:
        read_all(path, cameras=["agentview_image"])
    assert err.value.key == "obs/agentview_image"


def test_no_demos(tmp_path):
    import h5py

    path = tmp_path / "empty.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("data")
    with pytest.raises(ForkError, match="no demos") as err:
        read_all(path)
    assert err.value.file == path


def test_corrupt_object_header_names_file_demo_and_key(make_robomimic):
    import h5py

    path, _ = make_robomimic(1)
    with h5py.File(path) as f:
        address = h5py.h5o.get_info(f["data/demo_1/rewards"].id).addr  # the dataset's object header
    blob = bytearray(path.read_bytes())
    assert blob[address] == 1  # object header version 1
    blob[address] = 7
    path.write_bytes(bytes(blob))
    with pytest.raises(ForkError, match="corrupt object header") as err:  # h5py says KeyError
        read_all(path)
    assert (err.value.file, err.value.episode, err.value.key) == (path, "demo_1", "rewards")


BAD_ATTRS = {
    "num_samples a float": ({"num_samples": 30.5}, "attrs/num_samples", "expected an integer"),
    "num_samples a string": ({"num_samples": "thirty"}, "attrs/num_samples", "expected an integer"),
    "num_samples an array": ({"num_samples": np.array([30, 30])}, "attrs/num_samples", "expected an integer"),
    "num_samples a bool": ({"num_samples": True}, "attrs/num_samples", "expected an integer"),
    "true fork before the episode": ({"lerobot_fork_true_fork": -5}, "attrs/lerobot_fork_true_fork",
                                     "outside the episode"),
    "true fork beyond the episode": ({"lerobot_fork_true_fork": 30}, "attrs/lerobot_fork_true_fork",
                                     "outside the episode"),
    "command fork far beyond": ({"lerobot_fork_command_fork": 10**6}, "attrs/lerobot_fork_command_fork",
                                "outside the episode"),
    "pair id -1": ({"lerobot_fork_pair_id": -1}, "attrs/lerobot_fork_pair_id", "pair id must be >= 0"),
}


@pytest.mark.parametrize("case", list(BAD_ATTRS))
def test_bad_attribute_names_file_demo_and_key(make_robomimic, case):
    attrs, key, message = BAD_ATTRS[case]
    path, _ = make_robomimic(1, lengths=[30, 30], edit=lambda d: d["demo_1"]["attrs"].update(attrs))
    with pytest.raises(ForkError, match=message) as err:
        read_all(path)
    assert (err.value.file, err.value.episode, err.value.key) == (path, "demo_1", key)


def test_fork_at_the_last_frame_and_minus_one_are_accepted(make_robomimic):
    def mark(demos):
        demos["demo_0"]["attrs"].update(lerobot_fork_true_fork=-1, lerobot_fork_pair_id=0)
        demos["demo_1"]["attrs"].update(lerobot_fork_true_fork=29, lerobot_fork_pair_id=0)

    path, _ = make_robomimic(1, lengths=[30, 30], edit=mark)
    assert [e.record["true_fork"] for e in read_all(path)[1]] == [-1, 29]


NARROW = {  # how a float feature is stored -> words of the warning
    "float16 obs": (lambda a: a.astype(np.float16), "obs/object", "stored as float16"),
    "uint8 obs": (lambda a: (np.abs(a) * 10).astype(np.uint8), "obs/object", "stored as uint8"),
    "bool actions": (lambda a: a > 0, "actions", "stored as bool"),
    "absurd finite values": (lambda a: a * 1e6, "obs/object", "beyond +-1000"),
}


@pytest.mark.parametrize("case", list(NARROW))
def test_narrow_dtypes_and_absurd_values_are_one_warning_line(make_robomimic, case):
    change, key, words = NARROW[case]

    def edit(demos):
        for demo in demos.values():
            demo[key] = change(demo[key])

    path, _ = make_robomimic(2, edit=edit)
    with RobomimicReader(path, SPEC) as reader:
        list(reader)
        lines = reader.warnings.lines()
    mine = [line for line in lines if f"key {key}:" in line]
    assert len(mine) == 1 and words in mine[0] and f"file {path}" in mine[0] and "episode demo_0" in mine[0]
    assert "(and 3 more episode(s))" in mine[0]
    with RobomimicReader(make_robomimic(2)[0], SPEC) as clean:  # an unchanged file says nothing
        list(clean)
        assert clean.warnings.lines() == []
