"""The reactive expert's decisions and the progress measures, on hand-made observations (no simulator)."""

import numpy as np
import pytest

from lerobot_fork.sim import expert as ex

TARGET_CELLS = np.array([[0.0025, 0.1575, 0.8], [0.1975, 0.1575, 0.8], [0.0025, 0.4025, 0.8], [0.1975, 0.4025, 0.8]])
SCENE = ex.Scene.from_bin_centers(TARGET_CELLS, target_cell=3)
STYLE = ex.Style()  # the nominal demonstrator


def view(eef, can, opening=ex.OPENING_OPEN, quat=(1.0, 0.0, 0.0, 0.0)):
    return ex.View(np.asarray(eef, float), np.asarray(quat, float), np.asarray(can, float), float(opening))


def obs_dict(eef, can, opening):
    obj = np.zeros(14)
    obj[7:10] = can
    return {
        "robot0_eef_pos": np.asarray(eef),
        "robot0_eef_quat": np.array([1.0, 0, 0, 0]),
        "robot0_gripper_qpos": np.array([opening / 2, -opening / 2]),
        "object": obj,
    }


CAN = np.array([0.15, -0.2, ex.CAN_REST_Z])


def test_view_reads_can_position_from_the_robosuite_1_5_object_layout():
    v = ex.View.from_obs(obs_dict([0.0, 0.0, 1.0], CAN, 0.05))
    np.testing.assert_allclose(v.can, CAN)
    assert v.opening == pytest.approx(0.05)


@pytest.mark.parametrize(
    "eef, opening, phase, grip",
    [
        ([-0.05, -0.1, 1.0], ex.OPENING_OPEN, "approach", -1.0),  # far: go above the can
        ([0.15, -0.2, CAN[2] + 0.09], ex.OPENING_OPEN, "descend", -1.0),  # aligned above: descend
        ([0.15, -0.2, CAN[2] + 0.005], ex.OPENING_OPEN, "close", 1.0),  # fingers around it: close
        ([0.15, -0.2, CAN[2] + 0.005], 0.065, "close", 1.0),  # closing: keep closing
        ([0.15, -0.2, CAN[2] + 0.005], 0.010, "reopen", -1.0),  # closed on nothing: open again
        ([0.05, -0.2, CAN[2] + 0.01], ex.OPENING_OPEN, "rise", -1.0),  # low beside the can: rise first
        ([-0.05, -0.1, 1.0], 0.042, "reopen", -1.0),  # half-closed at the start: open first
    ],
)
def test_decide_before_the_grasp_follows_the_observation(eef, opening, phase, grip):
    decision = ex.decide(view(eef, CAN, opening), SCENE, STYLE)
    assert (decision.phase, decision.grip) == (phase, grip)


def test_descend_targets_the_can_and_approach_hovers_above_it():
    approach = ex.decide(view([-0.05, -0.1, 1.0], CAN), SCENE, STYLE)
    np.testing.assert_allclose(approach.goal, [CAN[0], CAN[1], CAN[2] + STYLE.hover])
    descend = ex.decide(view([0.15, -0.2, CAN[2] + 0.09], CAN), SCENE, STYLE)
    np.testing.assert_allclose(descend.goal, [CAN[0], CAN[1], CAN[2] + STYLE.grasp_dz])


def held(eef):
    eef = np.asarray(eef, float)
    return view(eef, eef - [0.0, 0.0, 0.005], opening=0.0497)


def test_holding_lifts_then_carries_then_lowers_over_the_placement_point():
    assert ex.decide(held([0.15, -0.2, 0.88]), SCENE, STYLE).phase == "lift"
    carry = ex.decide(held([0.15, -0.2, STYLE.carry_z]), SCENE, STYLE)
    place = SCENE.target_xy + ex.PLACE_BIAS + np.asarray(STYLE.place_offset)
    assert carry.phase == "carry" and carry.grip == 1.0
    np.testing.assert_allclose(carry.goal[:2], place)
    lower = ex.decide(held([place[0], place[1], STYLE.carry_z]), SCENE, STYLE)
    assert lower.phase == "lower" and lower.goal[2] == pytest.approx(STYLE.release_z)


def test_over_the_target_and_low_it_releases_then_retreats_once_open():
    place = SCENE.target_xy + ex.PLACE_BIAS
    low = held([place[0], place[1], STYLE.release_z])
    assert ex.decide(low, SCENE, STYLE).phase == "release"
    released = view(low.eef, [place[0], place[1], ex.CAN_REST_Z], opening=ex.OPENING_OPEN)
    retreat = ex.decide(released, SCENE, STYLE)
    assert retreat.phase == "retreat" and retreat.goal[2] == pytest.approx(STYLE.retreat_z)


def test_holding_means_fingers_stopped_on_the_can():
    assert held([0.1, 0.1, 1.0]).holding
    assert not view([0.1, 0.1, 1.0], [0.1, 0.1, 0.995], opening=0.005).holding  # closed on nothing
    assert not view([0.1, 0.1, 1.0], [0.2, 0.1, 0.995], opening=0.0497).holding  # can not between the fingers


def test_cells_and_targets():
    assert SCENE.cell_of(SCENE.target_xy) == 3
    assert SCENE.cell_of(np.array([0.0025, 0.1575])) == 0
    assert SCENE.cell_of(np.array([0.15, -0.2])) is None
    assert SCENE.retarget(1).target_cell == 1


def test_quat_error_is_zero_at_the_goal_and_the_rotation_angle_otherwise():
    q = np.array([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(ex.quat_error_axisangle(q, q), 0.0)
    angle = 0.3  # q rotated about world z by -angle: the error is +angle about z
    rz = np.array([0.0, 0.0, np.sin(-angle / 2), np.cos(-angle / 2)])
    x1, y1, z1, w1 = rz
    x0, y0, z0, w0 = q
    tilted = np.array([  # rz * q
        w1 * x0 + x1 * w0 + y1 * z0 - z1 * y0,
        w1 * y0 - x1 * z0 + y1 * w0 + z1 * x0,
        w1 * z0 + x1 * y0 - y1 * x0 + z1 * w0,
        w1 * w0 - x1 * x0 - y1 * y0 - z1 * z0,
    ])
    np.testing.assert_allclose(ex.quat_error_axisangle(q, tilted), [0.0, 0.0, angle], atol=1e-12)


def test_actions_stay_in_range_and_noise_comes_from_the_rng():
    v = view([-0.3, -0.4, 1.2], CAN)
    d = ex.decide(v, SCENE, STYLE)
    a1 = ex.to_action(v, d, STYLE, np.random.default_rng(0))
    a2 = ex.to_action(v, d, STYLE, np.random.default_rng(0))
    a3 = ex.to_action(v, d, STYLE, np.random.default_rng(1))
    assert a1.shape == (7,) and np.all(np.abs(a1) <= 1.0)
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, a3)


def test_styles_differ_between_attempts():
    s1, s2 = ex.Style.draw(np.random.default_rng(0)), ex.Style.draw(np.random.default_rng(1))
    assert s1 != s2 and s1 == ex.Style.draw(np.random.default_rng(0))


def test_progress_measures():
    start = ex.Start(eef=np.array([-0.05, -0.1, 1.0]), can=CAN.copy())
    assert ex.grasp_progress(view(start.eef, CAN), start) == pytest.approx(0.0)
    assert ex.grasp_progress(view([CAN[0], CAN[1], 1.0], CAN), start) == pytest.approx(1.0)
    assert ex.grasp_progress(held(CAN), start) is None
    assert ex.carry_progress(view(start.eef, CAN), SCENE, start) is None
    assert ex.carry_progress(held(CAN + [0, 0, 0.005]), SCENE, start) == pytest.approx(0.0, abs=1e-9)
    half_lift = ex.carry_progress(held(CAN + [0, 0, 0.005 + ex.LIFT_SPAN / 2]), SCENE, start)
    assert half_lift == pytest.approx(0.5)
    over_target = ex.carry_progress(held([*SCENE.target_xy, 1.05]), SCENE, start)
    assert over_target == pytest.approx(2.0)


@pytest.mark.parametrize("mode", ex.FAILURE_MODES)
def test_failure_behaviours_draw_their_choices_from_their_rng(mode):
    spec = ex.FAILURES[mode]
    assert spec.progress in ("grasp", "carry") and spec.window[0] < spec.window[1]
    b1 = spec.behaviour(SCENE, STYLE, np.random.default_rng(3))
    b2 = spec.behaviour(SCENE, STYLE, np.random.default_rng(3))
    v = held([0.15, -0.1, 1.04]) if spec.progress == "carry" else view([0.0, -0.15, 0.97], CAN)
    d1, d2 = b1.act(v), b2.act(v)
    np.testing.assert_array_equal(d1.goal, d2.goal)
    assert d1.grip == d2.grip and b1.steps == 1


def test_wrong_bin_never_picks_the_target_cell():
    cells = {ex.WrongBin(SCENE, STYLE, np.random.default_rng(s)).notes["cell"] for s in range(20)}
    assert cells == {0, 1, 2}


def test_toss_lets_go_only_outside_the_bins():
    toss = ex.Toss(SCENE, STYLE, np.random.default_rng(0))
    assert toss.act(held([0.15, -0.2, 1.05])).grip == 1.0
    assert toss.act(held([-0.3, -0.2, 1.05])).grip == -1.0


def test_to_action_is_the_command_plus_the_attempts_noise():
    v = view([0.1, -0.15, 0.95], CAN)
    d = ex.decide(v, SCENE, STYLE)
    rng = np.random.default_rng(3)
    noise = np.concatenate([rng.normal(0, STYLE.noise, 3), rng.normal(0, STYLE.rot_noise, 3), [0.0]])
    expected = np.clip(ex.command(v, d, STYLE) + noise, -1, 1)
    np.testing.assert_array_equal(ex.to_action(v, d, STYLE, np.random.default_rng(3)), expected)


def test_commands_differ_beyond_the_attempts_noise_or_on_the_gripper():
    a = np.zeros(7)
    b = a.copy()
    b[:3] = 0.9 * STYLE.noise
    b[3:6] = 0.9 * STYLE.rot_noise
    assert not ex.commands_differ(a, b, STYLE)
    b[1] = 1.1 * STYLE.noise
    assert ex.commands_differ(a, b, STYLE)
    c = a.copy()
    c[6] = 1.0
    assert ex.commands_differ(a, c, STYLE)


def test_a_miss_reaim_changes_no_command_while_the_position_command_is_clipped():
    miss = ex.Miss(SCENE, STYLE, np.random.default_rng(0))
    offset = np.array([*miss.notes["offset"], 0.0])
    for eef, clipped in (([-0.25, -0.55, 1.05], True), ([CAN[0], CAN[1], CAN[2] + STYLE.hover], False)):
        v = view(eef, CAN)
        expert = ex.command(v, ex.decide(v, SCENE, STYLE), STYLE)
        failure = ex.command(v, miss.act(v), miss.style)
        goal_gap = STYLE.gain * np.abs(offset[:2])  # unclipped, the re-aim moves the command by gain * offset
        assert ex.commands_differ(failure, expert, STYLE) != clipped
        if not clipped:
            np.testing.assert_allclose(np.abs(failure - expert)[:2], np.minimum(goal_gap, STYLE.max_speed))


def test_wrong_bin_commands_match_the_expert_while_lifting_and_leave_it_once_clear():
    wrong = ex.WrongBin(SCENE, STYLE, np.random.default_rng(0))
    for z, same in ((ex.CLEAR_Z - 0.05, True), (ex.CLEAR_Z + 0.02, False)):
        v = held([0.15, -0.2, z])
        expert = ex.command(v, ex.decide(v, SCENE, STYLE), STYLE)
        assert ex.commands_differ(ex.command(v, wrong.act(v), wrong.style), expert, STYLE) != same
