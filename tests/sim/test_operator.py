"""The operator demonstrator family: its motion model (pure numpy, on a point plant) and its generated files
(robosuite: ground truth, labels under replay, reproducibility, every mode, the adapter)."""

import json

import h5py
import numpy as np
import pytest

from lerobot_fork.sim import expert as ex
from lerobot_fork.sim import operator as op
from lerobot_fork.sim.generate import generate_can_paired
from lerobot_fork.sim.robomimic_file import GENERATOR_ATTR, TIMING_ATTR, read_ground_truth

SCENE = ex.Scene.from_bin_centers(np.array([[0.0, 0.1, 0.8], [0.0, 0.3, 0.8], [0.2, 0.1, 0.8], [0.2, 0.3, 0.8]]), 3)
MODES = op.OPERATOR_FAILURE_MODES


def _view(eef, can=(0.1, -0.25, ex.CAN_REST_Z), opening=ex.OPENING_OPEN):
    return ex.View(np.asarray(eef, float), ex.DOWN_QUAT.copy(), np.asarray(can, float), opening)


def _obs():
    return {"object": np.zeros(14)}


def _drive(operator, steps, eef=(0.1, -0.25, 1.05), gain=0.5):
    """A point plant: the eef moves `gain` of the commanded 5 cm per unit each step. -> commands, eef path."""
    eef, cmds, path = np.asarray(eef, float), [], []
    for _ in range(steps):
        phase, cmd, action = operator.act(_view(eef), _obs())
        cmds.append((phase, cmd, action))
        eef = eef + gain * 0.05 * action[:3]
        path.append(eef.copy())
    return cmds, np.array(path)


def _operator(seed=0, **style):
    rng = np.random.default_rng(seed)
    base = op.OperatorStyle.draw(rng)
    return op.Operator(SCENE, op.replace(base, **style) if style else base, np.random.default_rng(seed + 1),
                       np.random.default_rng(seed + 2))


def test_min_jerk_is_bell_shaped():
    s = np.array([op.min_jerk(t) for t in np.linspace(0, 1, 21)])
    speed = np.diff(s)
    assert s[0] == 0 and s[-1] == 1 and np.all(speed >= 0)
    assert np.argmax(speed) in (9, 10) and speed[0] < 0.1 * speed.max() and speed[-1] < 0.1 * speed.max()


def test_style_draw_covers_every_field_and_is_seeded():
    a, b = op.OperatorStyle.draw(np.random.default_rng(3)), op.OperatorStyle.draw(np.random.default_rng(3))
    assert a == b and set(op.STYLE_RANGES) | {"pause_steps"} == set(a.settings())
    for name, spec in op.STYLE_RANGES.items():
        value = getattr(a, name)
        if name == "side":
            assert value in spec
        elif name == "place_offset":
            assert all(spec[0] <= v <= spec[1] for v in value)
        elif isinstance(spec, list):
            assert spec[0] <= value <= spec[1]


def test_approach_is_a_sub_movement_not_a_proportional_step():
    """From rest, the operator's speed rises and falls (minimum jerk); the scripted expert starts at full speed."""
    operator = _operator(noise=0.0, pause_prob=0.0, overshoot=0.0, curve=0.0, rot_noise=0.0)
    start = (0.1, 0.35, 1.0)  # 0.6 m from the can
    cmds, _ = _drive(operator, 40, eef=start)
    size = np.array([np.linalg.norm(c[:3]) for _, c, _ in cmds])  # [T] commanded speed
    peak = int(np.argmax(size))
    assert peak >= 3 and size[0] < 0.5 * size[peak] and size[peak + 8] < size[peak]
    scripted = ex.command(_view(start), ex.decide(_view(start), SCENE, ex.Style()), ex.Style())
    assert np.abs(scripted[:3]).max() == pytest.approx(1.0)  # the scripted expert: saturated from the first step


def test_pauses_hold_still_at_decision_points():
    operator = _operator(pause_prob=1.0, noise=0.0, rot_noise=0.0)
    eef = np.array([0.1, -0.25, ex.CAN_REST_Z + operator.style.hover])  # over the can: descend is next
    phases = []
    for _ in range(30):
        phase, cmd, _ = operator.act(_view(eef), _obs())
        phases.append(phase)
        if phase == "pause":
            assert np.abs(cmd[:3]).max() < 0.05
    run = max(len(r) for r in "".join("p" if p == "pause" else "." for p in phases).split("."))
    assert op.OperatorStyle().pause_steps[0] <= run < op.OperatorStyle().pause_steps[1]


def test_drift_is_correlated_noise():
    operator = _operator(noise=0.08, drift_tau=10.0, pause_prob=0.0)
    cmds, _ = _drive(operator, 400, gain=0.0)  # the plant does not move: the action is command + drift
    residual = np.array([a[:3] - c[:3] for _, c, a in cmds])[:, 0]
    lag1 = np.corrcoef(residual[:-1], residual[1:])[0, 1]
    assert lag1 > 0.8  # exp(-1/10) = 0.9; the scripted expert's white noise has ~0
    assert 0.03 < residual.std() < 0.15


def test_shadow_goes_on_as_the_success_operator():
    operator = _operator(seed=4)
    _drive(operator, 5)
    shadow = operator.shadow()
    view = _view((0.12, -0.2, 1.0))
    assert np.array_equal(operator.act(view, _obs())[1], shadow.act(view, _obs())[1])


# ---------------------------------------------------------------- generated files (simulation)


@pytest.fixture(scope="module")
def operator_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("operator") / "pairs.hdf5"
    stats = generate_can_paired(path, len(MODES), 5, workers=1, failure_modes=MODES, progress=False,
                                family="operator")
    return path, stats


@pytest.mark.slow
def test_every_mode_with_its_ground_truth(operator_file):
    path, stats = operator_file
    truth = read_ground_truth(path)
    generator = json.loads(h5py.File(path, "r")["data"].attrs[GENERATOR_ATTR])
    assert generator["family"] == "operator" and generator["family_settings"] == {
        "style_ranges": op.STYLE_RANGES, "pause_steps": list(op.OperatorStyle.pause_steps)}
    assert generator["mode_counts"] == {m: 1 for m in MODES}
    assert sorted(t["failure_mode"] for t in truth if t["role"] == "failure") == sorted(MODES)
    with h5py.File(path, "r") as f:
        for t in truth:
            demo = f["data"][t["name"]]
            rewards, T = demo["rewards"][()], int(demo.attrs["num_samples"])
            can = demo["next_obs/object"][:, 7:10]  # [T, 3]
            if t["role"] == "success":
                assert rewards[-1] == 1.0 and t["command_fork"] == t["true_fork"]
                continue
            assert not rewards.any() and 0 < t["true_fork"] <= t["command_fork"] < T - 1
            if t["failure_mode"] == "toss":
                assert ex.outside_bins(can[-1, :2], margin=0.0) and can[-1, 2] < ex.CAN_GONE_Z
            if t["failure_mode"] in ("knock", "hesitate"):
                assert can[:, 2].max() < ex.CAN_REST_Z + 0.03  # never lifted
            if t["failure_mode"] == "dropback":
                assert can[:, 2].max() > ex.CAN_REST_Z + 0.03 and can[-1, 2] < ex.CAN_REST_Z + 0.02
                assert np.all((can[-1, :2] > ex.BIN1_XY[:, 0]) & (can[-1, :2] < ex.BIN1_XY[:, 1]))
    assert stats["lengths"]["success"]["median"] > stats["lengths"]["failure"]["median"]


@pytest.mark.slow
def test_labels_hold_when_stored_states_are_replayed(operator_file):
    from lerobot_fork.sim.robosuite_can import is_success, make_can_env, reset_to

    path, _ = operator_file
    with h5py.File(path, "r") as f:
        env = make_can_env(json.loads(f["data"].attrs["env_args"]))
        env.reset()
        for t in read_ground_truth(path):
            demo = f["data"][t["name"]]
            reset_to(env, demo["states"][-1])
            env.step(demo["actions"][-1])
            assert is_success(env) == (t["role"] == "success"), t["name"]


@pytest.mark.slow
def test_same_seed_same_file_and_the_families_differ_on_the_same_initial_state(operator_file, tmp_path):
    path, _ = operator_file
    again = tmp_path / "again.hdf5"
    generate_can_paired(again, len(MODES), 5, workers=2, failure_modes=MODES, progress=False, family="operator")
    scripted = tmp_path / "scripted.hdf5"
    generate_can_paired(scripted, 1, 5, workers=1, failure_modes=("toss",), progress=False)

    def contents(p):
        out = {}
        with h5py.File(p, "r") as f:
            f.visititems(lambda name, obj: out.update(
                {name: obj[()]} if isinstance(obj, h5py.Dataset) else {},
                **{f"{name}@{k}": v for k, v in obj.attrs.items() if k != TIMING_ATTR}))
        return out

    a, b = contents(path), contents(again)
    assert a.keys() == b.keys()
    for key in a:
        assert (np.array_equal(a[key], b[key]) if isinstance(a[key], np.ndarray) else a[key] == b[key]), key
    with h5py.File(path, "r") as f, h5py.File(scripted, "r") as g:
        o, s = f["data/demo_0"], g["data/demo_0"]  # pair 0's success in both families
        np.testing.assert_array_equal(o["states"][0], s["states"][0])  # one initial state
        def lag1_of_changes(actions):  # lag-1 autocorrelation of the action changes
            d = np.diff(actions[:, :3], axis=0)  # [T-1, 3]
            return float(np.mean([np.corrcoef(d[:-1, k], d[1:, k])[0, 1] for k in range(3)]))

        # smooth sub-movements and a slow drift vs a proportional command plus white noise (seen on 20 pairs of
        # 100-pair files: operator 0.12..0.52, scripted -0.22..0.08)
        operator_lag = np.mean([lag1_of_changes(f["data"][n]["actions"][()]) for n in f["data"]])
        scripted_lag = np.mean([lag1_of_changes(g["data"][n]["actions"][()]) for n in g["data"]])
        assert operator_lag > scripted_lag + 0.15, (operator_lag, scripted_lag)


@pytest.mark.slow
def test_round_trip_through_the_adapter(operator_file, tmp_path):
    from lerobot_fork.datasets import convert_robomimic, episode_table

    path, _ = operator_file
    root = convert_robomimic(path, "local/operator", tmp_path / "lerobot")
    truth = read_ground_truth(path)
    for episode, t in zip(episode_table(root), truth, strict=True):
        assert (episode["pair_id"], episode["role"], episode["true_fork"], episode["command_fork"]) == \
            (t["pair_id"], t["role"], t["true_fork"], t["command_fork"])
        assert episode["failure_mode"] in (t["failure_mode"], t["failure_mode"] or None)
