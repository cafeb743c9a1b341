import json

import pytest

from lerobot_fork.datasets.adapter_spec import available_adapters, load_adapter_spec, parse_adapter_spec
from lerobot_fork.errors import ForkError


def can_paired_raw() -> dict:
    return json.loads(load_adapter_spec("robomimic_can_paired").path.read_text())


def test_can_paired_spec_by_name():
    spec = load_adapter_spec("robomimic_can_paired")
    assert spec.family == "robomimic_can_paired"
    assert spec.fps == 20
    assert spec.state_keys == ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")
    assert spec.environment_state_keys == ("object",)
    assert spec.dims["object"] == 14 and spec.dims["actions"] == 7
    assert spec.success_rule == "return_positive"
    assert spec.pairing_rule == "same_init_state"
    assert set(spec.cameras) == {"agentview_image", "robot0_eye_in_hand_image"}


def test_every_shipped_spec_loads():
    assert {"robomimic_can_paired", "robomimic_lift"} <= set(available_adapters())
    for family in available_adapters():
        assert load_adapter_spec(family).family == family


def test_spec_by_path(tmp_path):
    raw = {**can_paired_raw(), "family": "my_can", "task": "other task"}
    path = tmp_path / "my_can.json"
    path.write_text(json.dumps(raw))
    spec = load_adapter_spec(path)
    assert (spec.family, spec.task, spec.path) == ("my_can", "other task", path)
    assert load_adapter_spec(str(path)).family == "my_can"


def test_unknown_family_lists_the_known_ones():
    with pytest.raises(ForkError, match="robomimic_can_paired"):
        load_adapter_spec("no_such_family")


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (lambda r: r.update(stat_keys=["x"]), None),  # typo of state_keys
        (lambda r: r.pop("task"), "task"),
        (lambda r: r.update(fps="20"), "fps"),
        (lambda r: r.update(fps=0), "fps"),
        (lambda r: r.update(format="other/1"), "format"),
        (lambda r: r.update(state_keys=[]), "state_keys"),
        (lambda r: r.update(state_keys=["a", "a"]), "state_keys"),
        (lambda r: r.update(success={"rule": "vibes"}), "success.rule"),
        (lambda r: r.update(success={"rule": "mask"}), "success.mask"),
        (lambda r: r["dims"].update(object=-1), "dims.object"),
        (lambda r: r["column_names"].update(actions=["a"]), "column_names.actions"),
        (lambda r: r.update(pairing={"rule": "nearest"}), "pairing.rule"),
        (lambda r: r["cameras"].update(agentview_image="a.b"), "cameras.agentview_image"),
    ],
)
def test_bad_spec_names_the_key(change, key):
    raw = can_paired_raw()
    change(raw)
    with pytest.raises(ForkError) as err:
        parse_adapter_spec(raw)
    assert err.value.key == key


def test_unreadable_spec_names_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(ForkError, match="cannot read adapter spec") as err:
        load_adapter_spec(path)
    assert err.value.file == path
