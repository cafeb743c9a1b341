"""The paired Can generator: RoboMimic layout, ground truth, labels under replay, reproducibility."""

import json

import h5py
import numpy as np
import pytest

from lerobot_fork.errors import ForkError
from lerobot_fork.sim import expert as ex
from lerobot_fork.sim.generate import _split, generate_can_paired, pair_mode, pair_plan
from lerobot_fork.sim.robomimic_file import GENERATOR_ATTR, TIMING_ATTR, read_ground_truth
from lerobot_fork.sim.robosuite_can import LOWDIM_KEYS, is_success, make_can_env, reset_to

PAIRS, SEED, MODES = 2, 7, ("toss", "miss")  # as in conftest.paired_file


def test_the_shared_file_is_the_one_these_tests_describe(paired_spec):
    assert paired_spec == (PAIRS, SEED, MODES)


def test_modes_are_balanced_in_blocks_and_seeded():
    modes = ("toss", "drop", "wrong_bin", "miss")
    drawn = [pair_mode(3, i, modes) for i in range(8)]
    assert sorted(drawn[:4]) == sorted(modes) and sorted(drawn[4:]) == sorted(modes)
    assert drawn == [pair_mode(3, i, modes) for i in range(8)]
    assert any(drawn != [pair_mode(s, i, modes) for i in range(8)] for s in range(4, 8))


def test_fork_thresholds_fall_in_the_modes_windows():
    for i in range(20):
        plan = pair_plan(0, i, ex.FAILURE_MODES)
        low, high = ex.FAILURES[plan.mode].window
        assert low <= plan.threshold <= high
    assert len({pair_plan(0, i, ("toss",)).threshold for i in range(20)}) == 20


def test_validation_split_is_by_pair():
    valid = _split(0, 20, 0.1)
    assert len(valid) == 2 and valid <= set(range(20)) and valid == _split(0, 20, 0.1)
    assert len(_split(0, 2, 0.1)) == 1 and _split(0, 5, 0.0) == set()


@pytest.mark.parametrize(
    "kwargs, match",
    [({"failure_modes": ("fling",)}, "failure modes"), ({"pairs": 0}, "pairs"), ({"workers": 0}, "workers")],
)
def test_bad_arguments_are_refused_before_any_simulation(tmp_path, kwargs, match):
    args = {"out": tmp_path / "x.hdf5", "pairs": 1, "seed": 0, **kwargs}
    with pytest.raises(ForkError, match=match):
        generate_can_paired(**args)
    assert not any(tmp_path.iterdir())


def test_an_existing_output_is_refused(tmp_path):
    out = tmp_path / "x.hdf5"
    out.write_bytes(b"keep")
    with pytest.raises(ForkError, match="exists"):
        generate_can_paired(out, 1, 0)
    assert out.read_bytes() == b"keep"


@pytest.mark.slow
def test_file_has_the_robomimic_low_dim_layout(paired_file):
    path, stats = paired_file
    with h5py.File(path, "r") as f:
        data = f["data"]
        assert sorted(data) == [f"demo_{i}" for i in range(2 * PAIRS)]
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == "PickPlaceCan" and env_args["env_kwargs"]["control_freq"] == 20
        total = 0
        for name in data:
            demo = data[name]
            T = int(demo.attrs["num_samples"])
            total += T
            assert demo["actions"].shape == (T, 7) and demo["actions"].dtype == np.float64
            assert np.abs(demo["actions"][()]).max() <= 1.0
            assert demo["states"].shape == (T, 71) and demo["rewards"].shape == (T,) and demo["dones"].shape == (T,)
            assert "<mujoco" in demo.attrs["model_file"]
            for group in ("obs", "next_obs"):
                assert set(demo[group]) == set(LOWDIM_KEYS)
                assert demo[group]["object"].shape == (T, 14)
                assert demo[group]["robot0_eef_pos"].shape == (T, 3)
            np.testing.assert_array_equal(demo["next_obs/robot0_eef_pos"][:-1], demo["obs/robot0_eef_pos"][1:])
        assert data.attrs["total"] == total == stats["total_samples"]
        masks = {k: {n.decode() for n in f["mask"][k][()]} for k in f["mask"]}
    assert set(masks) == {"train", "valid"} and masks["train"] | masks["valid"] == {f"demo_{i}" for i in range(4)}
    assert not masks["train"] & masks["valid"]
    truth = {t["name"]: t for t in read_ground_truth(path)}
    for split in masks.values():  # a pair never straddles the split
        assert len({truth[n]["pair_id"] for n in split}) * 2 == len(split)


@pytest.mark.slow
def test_ground_truth_rewards_and_dones(paired_file):
    path, _ = paired_file
    truth = read_ground_truth(path)
    assert [t["role"] for t in truth].count("success") == PAIRS
    assert sorted({t["failure_mode"] for t in truth if t["role"] == "failure"}) == sorted(MODES)
    generator = json.loads(h5py.File(path, "r")["data"].attrs[GENERATOR_ATTR])
    assert generator["seed"] == SEED and generator["mode_counts"] == {m: 1 for m in MODES}
    assert set(generator["redraws"]) == {"success", "failure", "initial_state"}
    with h5py.File(path, "r") as f:
        for t in truth:
            demo = f["data"][t["name"]]
            rewards, dones, T = demo["rewards"][()], demo["dones"][()], int(demo.attrs["num_samples"])
            if t["role"] == "success":
                assert rewards.sum() > 0 and rewards[-1] == 1.0 and dones[-1] == 1 and dones[:-1].sum() == 0
                assert t["failure_mode"] == "" and -1 <= t["true_fork"] < T
                assert t["command_fork"] == t["true_fork"]
            else:
                assert not rewards.any() and not dones.any()
                assert 0 < t["true_fork"] <= t["command_fork"] < T - 1  # commands leave the expert's at or after it
    by_pair = {}
    for t in truth:
        by_pair.setdefault(t["pair_id"], {})[t["role"]] = t["name"]
    with h5py.File(path, "r") as f:
        for pair in by_pair.values():  # both attempts start from the same recorded state
            s = f["data"][pair["success"]]["states"][0]
            np.testing.assert_array_equal(s, f["data"][pair["failure"]]["states"][0])
            a_s, a_f = (f["data"][pair[r]]["actions"][()] for r in ("success", "failure"))
            n = min(len(a_s), len(a_f))
            assert not np.array_equal(a_s[:n], a_f[:n])  # never identical attempts


@pytest.mark.slow
def test_labels_hold_when_the_stored_states_are_replayed(paired_file):
    path, _ = paired_file
    with h5py.File(path, "r") as f:
        env = make_can_env(json.loads(f["data"].attrs["env_args"]))
        env.reset()
        for t in read_ground_truth(path):
            demo = f["data"][t["name"]]
            states, actions, rewards = demo["states"][()], demo["actions"][()], demo["rewards"][()]
            replayed = []
            for state in states:
                reset_to(env, state)
                replayed.append(is_success(env))
            reset_to(env, states[-1])
            env.step(actions[-1])
            final = is_success(env)
            if t["role"] == "success":
                assert final
                # a state after a rewarded step is a solved state
                assert all(replayed[i + 1] for i in np.flatnonzero(rewards[:-1]))
            else:
                assert not final and not any(replayed)
            can_z = demo["obs/object"][:, 9]  # [T]
            if t["failure_mode"] == "toss":
                assert can_z[: t["true_fork"] + 1].max() > ex.CAN_REST_Z + 0.04  # grasped and lifted by the fork
                final_can = demo["next_obs/object"][-1, 7:10]
                assert ex.outside_bins(final_can[:2], margin=0.0) and final_can[2] < ex.CAN_GONE_Z  # thrown out
            if t["failure_mode"] == "miss":
                assert demo["next_obs/object"][:, 9].max() < ex.CAN_REST_Z + 0.03  # never lifted


@pytest.mark.slow
def test_the_same_seed_gives_the_same_file_whatever_the_workers(paired_file, tmp_path):
    path, _ = paired_file
    again = tmp_path / "again.hdf5"
    generate_can_paired(again, PAIRS, SEED, workers=2, failure_modes=MODES, progress=False)

    def contents(p):
        out = {}
        with h5py.File(p, "r") as f:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    out[name] = obj[()]
                out.update({f"{name}@{k}": v for k, v in obj.attrs.items() if k != TIMING_ATTR})
            f.visititems(visit)
        return out

    a, b = contents(path), contents(again)
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), key
        else:
            assert a[key] == b[key], key
    # byte for byte (issue 18 item 3): no wall-clock figure in the file; the code revision is in it
    import hashlib

    assert hashlib.sha256(path.read_bytes()).digest() == hashlib.sha256(again.read_bytes()).digest()
    with h5py.File(again, "r") as f:
        assert TIMING_ATTR not in f["data"].attrs and "lerobot_fork_code_revision" in f["data"].attrs


@pytest.mark.slow
def test_round_trip_through_the_adapter(paired_file, tmp_path):
    pytest.importorskip("lerobot_fork.datasets.robomimic_convert")
    from lerobot_fork.datasets import convert_robomimic, episode_table

    path, _ = paired_file
    root = convert_robomimic(path, "local/can_paired_test", tmp_path / "lerobot")
    table = episode_table(root)
    truth = read_ground_truth(path)
    assert len(table) == len(truth)
    for episode, t in zip(table, truth):
        assert episode["source_demo"] == t["name"]
        assert (episode["pair_id"], episode["role"], episode["true_fork"]) == (t["pair_id"], t["role"], t["true_fork"])
        assert episode["command_fork"] == t["command_fork"] is not None
        assert episode["failure_mode"] in (t["failure_mode"], None if t["failure_mode"] == "" else t["failure_mode"])
        assert episode["success"] == (t["role"] == "success")
