"""A reactive scripted demonstrator for PickPlaceCan, and the failure behaviours that leave it at a fork.

Pure numpy: it reads robomimic low-dim observations (`robot0_eef_pos`, `robot0_eef_quat`,
`robot0_gripper_qpos`, `object`) and returns 7-D OSC_POSE delta actions. No simulator import.

The success expert has no hidden counters or phase flags: every decision follows from what a policy
observes, so behaviour cloning can learn it.
    - not holding, can off target: hover over the can; descend once aligned; close once the fingers are
      around it; re-open if the gripper closed on nothing.
    - holding (fingers stopped on the can): lift, carry over the target bin, lower.
    - can over the target bin and low: open; once open, retreat upward.
Per-attempt variation (`Style`) sets gains, speed, noise, heights and the placement point, so two attempts
are never identical.

A failure attempt runs the same expert until a per-pair progress threshold `u` is crossed (the true fork),
then a `FailureBehaviour` takes over: `toss` (fling the can out of the workspace), `drop` (open during
transport), `wrong_bin` (carry to and release over another bin cell), `miss` (grasp beside the can, then
wander). Progress is observed too (`grasp_progress`, `carry_progress`), so the success attempt of a pair gets
its aligned fork step from the same threshold.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

# Geometry of robosuite 1.5.1 PickPlaceCan with the Panda gripper (measured; see tests/sim).
CAN_REST_Z = 0.86  # can centre resting on a bin floor
BIN_WALL_TOP_Z = 0.90  # top of the bin walls and of bin2's dividers
BIN_CELL_HALF = np.array([0.0975, 0.1225])  # half-size (x, y) of one of bin2's four cells
BIN1_XY = np.array([[-0.10, 0.30], [-0.50, 0.00]])  # [axis, (low, high)] the start bin's inner footprint
BIN2_XY = np.array([[-0.10, 0.30], [0.03, 0.53]])  # [axis, (low, high)] the target bins' footprint
OPENING_OPEN = 0.079  # finger opening (qpos[0] - qpos[1]) when fully open
OPENING_ON_CAN = 0.056  # below this the fingers have closed on something: the can, or nothing
OPENING_EMPTY = 0.030  # below this the fingers closed on nothing
OPENING_RELEASED = 0.072  # above this the gripper reads open again
REACH_XY = 0.02  # the can is between the fingers when the eef is this close in xy
REACH_Z = 0.03  # ... and this close in height
LIFT_SPAN = 0.10  # carry_progress counts lifting over this many metres of can rise
DOWN_QUAT = np.array([1.0, 0.0, 0.0, 0.0])  # xyzw: gripper pointing straight down
PLACE_BIAS = np.array([-0.025, -0.035])  # placement point relative to a cell centre: toward the robot, in reach
GRASP_LOW = 0.018  # the eef is low enough to grasp this far above the can centre (it bottoms out at ~0.005)
ROT_GAIN, ROT_CLIP = 0.5, 0.15  # weak pull toward DOWN_QUAT: stops drift, lets the wrist tilt at the reach edge
FAILURE_MODES = ("toss", "drop", "wrong_bin", "miss")
CLEAR_Z = 0.96  # a held can's bottom clears the bin walls once the eef is this high
WANDER_LEG = 20  # steps per leg of a missed grasp's wandering
CAN_GONE_Z = 0.78  # a can below this (the bin floors are at 0.80-0.82) has left the workspace


@dataclass(frozen=True)
class Scene:
    """What the task fixes and the demonstrator knows: where the can must go."""

    target_xy: np.ndarray  # [2] centre of the can's bin cell
    cells_xy: np.ndarray  # [4, 2] centres of all four cells of the target bin
    target_cell: int = 3  # index of the can's cell in cells_xy

    @classmethod
    def from_bin_centers(cls, bin_centers: np.ndarray, target_cell: int) -> Scene:
        centers = np.asarray(bin_centers, dtype=np.float64)  # [4, 3]
        return cls(target_xy=centers[target_cell, :2].copy(), cells_xy=centers[:, :2].copy(), target_cell=target_cell)

    def retarget(self, cell: int) -> Scene:
        return replace(self, target_xy=self.cells_xy[cell].copy(), target_cell=cell)

    def cell_of(self, xy: np.ndarray) -> int | None:
        """Index of the bin cell whose footprint holds `xy` (with the can's radius as margin), else None."""
        inside = np.all(np.abs(self.cells_xy - xy[None]) < BIN_CELL_HALF[None] - 0.02, axis=1)  # [4]
        return int(np.argmax(inside)) if inside.any() else None


@dataclass(frozen=True)
class Style:
    """One attempt's demonstrator variation (drawn per attempt, fixed within it)."""

    gain: float = 10.0  # position action = gain * (goal - eef)
    max_speed: float = 1.0  # clip of the position action
    noise: float = 0.04  # std of Gaussian noise on the position action
    rot_noise: float = 0.02  # std of Gaussian noise on the rotation action
    hover: float = 0.09  # approach height above the can centre
    grasp_dz: float = 0.0  # grasp height relative to the can centre
    carry_z: float = 1.04  # eef height while carrying
    release_z: float = 0.94  # eef height at which the can is released over the bin
    place_offset: tuple[float, float] = (0.0, 0.0)  # placement point relative to the cell centre
    retreat_z: float = 1.05  # eef height to retreat to after release

    @classmethod
    def draw(cls, rng: np.random.Generator) -> Style:
        return cls(
            gain=float(rng.uniform(8.0, 16.0)),
            max_speed=float(rng.uniform(0.75, 1.0)),
            noise=float(rng.uniform(0.02, 0.06)),
            rot_noise=float(rng.uniform(0.01, 0.03)),
            hover=float(rng.uniform(0.06, 0.12)),
            grasp_dz=float(rng.uniform(-0.012, 0.0)),
            carry_z=float(rng.uniform(1.0, 1.08)),
            release_z=float(rng.uniform(0.92, 0.97)),
            place_offset=(float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.02, 0.02))),
            retreat_z=float(rng.uniform(1.02, 1.10)),
        )


@dataclass(frozen=True)
class View:
    """The quantities the expert decides from, read from one robomimic low-dim observation."""

    eef: np.ndarray  # [3] eef position
    eef_quat: np.ndarray  # [4] xyzw
    can: np.ndarray  # [3] can position
    opening: float  # finger opening qpos[0] - qpos[1]

    @classmethod
    def from_obs(cls, obs: dict) -> View:
        gripper = np.asarray(obs["robot0_gripper_qpos"])  # [2]
        return cls(
            eef=np.asarray(obs["robot0_eef_pos"], dtype=np.float64),
            eef_quat=np.asarray(obs["robot0_eef_quat"], dtype=np.float64),
            can=np.asarray(obs["object"], dtype=np.float64)[7:10],  # robosuite 1.5 order: to_eef(7), pos(3), quat(4)
            opening=float(gripper[0] - gripper[1]),
        )

    @property
    def can_between_fingers(self) -> bool:
        rel = self.can - self.eef  # [3]
        return bool(np.linalg.norm(rel[:2]) < REACH_XY and abs(rel[2]) < REACH_Z)

    @property
    def holding(self) -> bool:
        """Fingers stopped on the can: closed past OPENING_ON_CAN but not empty, with the can between them."""
        return OPENING_EMPTY < self.opening < OPENING_ON_CAN and self.can_between_fingers


@dataclass(frozen=True)
class Decision:
    goal: np.ndarray  # [3] position the eef moves toward
    grip: float  # -1 open, +1 close
    phase: str  # a name for what the expert is doing (for logs and tests only, never read back)


def decide(view: View, scene: Scene, style: Style) -> Decision:
    """The success expert's decision from one observation. Pure and stateless."""
    eef, can = view.eef, view.can
    place_xy = scene.target_xy + PLACE_BIAS + np.asarray(style.place_offset)  # [2]
    can_on_target = scene.cell_of(can[:2]) == scene.target_cell and can[2] < BIN_WALL_TOP_Z + 0.08

    # Over the target and low (or already let go there): open, then retreat once the gripper reads open.
    if can_on_target and (not view.holding or eef[2] < style.release_z + 0.01):
        if view.opening < OPENING_RELEASED:
            return Decision(eef.copy(), -1.0, "release")
        return Decision(np.array([eef[0], eef[1], style.retreat_z]), -1.0, "retreat")

    if view.holding:
        to_place = np.linalg.norm(eef[:2] - place_xy)
        if to_place < 0.025:
            return Decision(np.array([place_xy[0], place_xy[1], style.release_z]), 1.0, "lower")
        clear = eef[2] > CLEAR_Z
        if not clear:
            return Decision(np.array([eef[0], eef[1], style.carry_z]), 1.0, "lift")
        return Decision(np.array([place_xy[0], place_xy[1], style.carry_z]), 1.0, "carry")

    rel_xy = np.linalg.norm(can[:2] - eef[:2])
    grasp_z = can[2] + style.grasp_dz
    # Closed on nothing (or on the can's edge without holding it): open again and back off upward.
    if view.opening < OPENING_ON_CAN:
        return Decision(np.array([eef[0], eef[1], max(eef[2], grasp_z + style.hover)]), -1.0, "reopen")
    closing = view.opening < OPENING_OPEN - 0.004
    low = eef[2] < can[2] + GRASP_LOW
    descending = eef[2] < can[2] + style.hover - 0.02
    if (low and rel_xy < 0.012) or (closing and rel_xy < 0.025 and eef[2] < grasp_z + 0.03):
        return Decision(np.array([can[0], can[1], grasp_z]), 1.0, "close")
    if rel_xy < 0.012 or (descending and rel_xy < 0.025):
        return Decision(np.array([can[0], can[1], grasp_z]), -1.0, "descend")
    if eef[2] < can[2] + 0.05 and rel_xy > 0.03:  # too low to slide over: rise first
        return Decision(np.array([eef[0], eef[1], can[2] + style.hover]), -1.0, "rise")
    return Decision(np.array([can[0], can[1], can[2] + style.hover]), -1.0, "approach")


def quat_error_axisangle(q_goal: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Axis-angle of the rotation that takes xyzw quaternion q to q_goal (world frame).  # [3]"""
    x1, y1, z1, w1 = q_goal
    x0, y0, z0, w0 = -q[0], -q[1], -q[2], q[3]  # conjugate of q
    d = np.array([  # q_goal * conj(q)
        w1 * x0 + x1 * w0 + y1 * z0 - z1 * y0,
        w1 * y0 - x1 * z0 + y1 * w0 + z1 * x0,
        w1 * z0 + x1 * y0 - y1 * x0 + z1 * w0,
        w1 * w0 - x1 * x0 - y1 * y0 - z1 * z0,
    ])
    if d[3] < 0:
        d = -d
    sin_half = np.linalg.norm(d[:3])
    if sin_half < 1e-9:
        return np.zeros(3)
    angle = 2.0 * np.arctan2(sin_half, d[3])
    return d[:3] / sin_half * angle


def command(view: View, decision: Decision, style: Style) -> np.ndarray:
    """The noise-free 7-D OSC_POSE command toward the decision's goal, with the attempt's gain and speed.  # [7]"""
    cmd = np.zeros(7)
    cmd[:3] = np.clip(style.gain * (decision.goal - view.eef), -style.max_speed, style.max_speed)
    cmd[3:6] = np.clip(ROT_GAIN * quat_error_axisangle(DOWN_QUAT, view.eef_quat), -ROT_CLIP, ROT_CLIP)
    cmd[6] = decision.grip
    return cmd


def to_action(view: View, decision: Decision, style: Style, rng: np.random.Generator) -> np.ndarray:
    """`command` plus the attempt's Gaussian noise, clipped to [-1, 1].  # [7]"""
    action = command(view, decision, style)
    action[:3] += rng.normal(0.0, style.noise, 3)
    action[3:6] += rng.normal(0.0, style.rot_noise, 3)
    return np.clip(action, -1.0, 1.0)


def commands_differ(a: np.ndarray, b: np.ndarray, style: Style) -> bool:
    """Two noise-free commands differ by more than the attempt's own noise: a position or rotation column by
    more than its noise std, or the gripper command at all."""
    return bool(
        np.any(np.abs(a[:3] - b[:3]) > style.noise)
        or np.any(np.abs(a[3:6] - b[3:6]) > style.rot_noise)
        or a[6] != b[6]
    )


# ---------------------------------------------------------------- progress (where a fork may fall)


@dataclass(frozen=True)
class Start:
    """Observed at the attempt's first step; progress is measured from here."""

    eef: np.ndarray  # [3]
    can: np.ndarray  # [3]

    @classmethod
    def from_view(cls, view: View) -> Start:
        return cls(eef=view.eef.copy(), can=view.can.copy())


def grasp_progress(view: View, start: Start) -> float | None:
    """Approach progress in [0, 1] (eef's xy distance to the can, relative to the start); None once holding."""
    if view.holding:
        return None
    d0 = max(np.linalg.norm(start.can[:2] - start.eef[:2]), 1e-6)
    return float(np.clip(1.0 - np.linalg.norm(view.can[:2] - view.eef[:2]) / d0, 0.0, 1.0))


def carry_progress(view: View, scene: Scene, start: Start) -> float | None:
    """Progress in [0, 2] while holding: lift (0..1 over LIFT_SPAN of can rise), then transport toward the
    target (1..2); None when not holding."""
    if not view.holding:
        return None
    lift = np.clip((view.can[2] - start.can[2]) / LIFT_SPAN, 0.0, 1.0)
    d0 = max(np.linalg.norm(scene.target_xy - start.can[:2]), 1e-6)
    transport = np.clip(1.0 - np.linalg.norm(scene.target_xy - view.can[:2]) / d0, 0.0, 1.0)
    return float(lift + (transport if lift >= 1.0 else 0.0))


# ---------------------------------------------------------------- failure behaviours


@dataclass
class FailureBehaviour:
    """What a failure does after its fork. Stateful (the unsafe suffix needn't be learnable)."""

    scene: Scene
    style: Style
    rng: np.random.Generator
    steps: int = 0  # steps taken since the fork
    notes: dict = field(default_factory=dict)

    def __post_init__(self):
        self.setup()

    def setup(self) -> None:
        """Draw this failure's own choices (aim, timing) from `rng`."""

    def act(self, view: View) -> Decision:  # pragma: no cover - abstract
        raise NotImplementedError

    def finished(self, view: View) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def failed_as_intended(self, final: View, trace: list[View]) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError


class Toss(FailureBehaviour):
    """Swing the grasped can out over the edge of the bins and let go mid-swing: it leaves the workspace."""

    def setup(self):
        side = self.rng.choice(["front", "left", "right"], p=[0.6, 0.2, 0.2])
        if side == "front":  # toward the robot, past bin1/bin2's near wall (x < -0.1)
            self.notes["aim"] = np.array([-0.32, self.rng.uniform(-0.35, 0.35)])
        elif side == "right":  # past bin1's outer wall (y < -0.5)
            self.notes["aim"] = np.array([self.rng.uniform(-0.25, 0.05), -0.68])
        else:  # past bin2's outer wall (y > 0.53)
            self.notes["aim"] = np.array([self.rng.uniform(-0.25, 0.05), 0.70])
        self.notes["side"] = str(side)
        self.notes["swing_z"] = float(self.rng.uniform(1.05, 1.15))
        self.notes["tail"] = int(self.rng.integers(2, 6))  # steps recorded once the can has fallen away
        self.style = replace(self.style, gain=20.0, max_speed=1.0)  # a fast swing

    def act(self, view: View) -> Decision:
        self.steps += 1
        aim = self.notes["aim"]
        outside = outside_bins(view.eef[:2], margin=0.04)
        if outside and "released_at" not in self.notes:
            self.notes["released_at"] = self.steps
        if "released_at" in self.notes and "gone_at" not in self.notes and view.can[2] < CAN_GONE_Z:
            self.notes["gone_at"] = self.steps
        grip = -1.0 if "released_at" in self.notes else 1.0
        return Decision(np.array([aim[0], aim[1], self.notes["swing_z"]]), grip, "toss")

    def finished(self, view: View) -> bool:
        gone = self.notes.get("gone_at")
        return (gone is not None and self.steps - gone >= self.notes["tail"]) or self.steps > 150

    def failed_as_intended(self, final: View, trace: list[View]) -> bool:
        fallen = final.can[2] < CAN_GONE_Z and not final.can_between_fingers
        return "gone_at" in self.notes and fallen and outside_bins(final.can[:2], margin=0.0)


class Drop(FailureBehaviour):
    """Let go during transport, keep drifting toward the bin a few steps, then stop and hover."""

    def setup(self):
        self.notes["drift"] = int(self.rng.integers(3, 9))
        self.notes["hover"] = int(self.rng.integers(18, 32))  # the suffix outlasts the miner's H + Delta = 20

    def act(self, view: View) -> Decision:
        self.steps += 1
        if self.steps <= self.notes["drift"]:
            goal = np.array([*self.scene.target_xy, view.eef[2]])
        else:
            goal = view.eef.copy()
        return Decision(goal, -1.0, "drop")

    def finished(self, view: View) -> bool:
        return self.steps >= self.notes["drift"] + self.notes["hover"]

    def failed_as_intended(self, final: View, trace: list[View]) -> bool:
        not_held = final.opening > OPENING_RELEASED and not final.can_between_fingers
        return not_held and self.scene.cell_of(final.can[:2]) != self.scene.target_cell


class WrongBin(FailureBehaviour):
    """Carry the can to another cell of the target bin and place it there with the expert's own motions."""

    def setup(self):
        others = [c for c in range(len(self.scene.cells_xy)) if c != self.scene.target_cell]
        self.notes["cell"] = int(self.rng.choice(others))
        self.notes["wrong"] = self.scene.retarget(self.notes["cell"])

    def act(self, view: View) -> Decision:
        self.steps += 1
        decision = decide(view, self.notes["wrong"], self.style)
        if decision.phase == "retreat":
            self.notes.setdefault("retreat_at", self.steps)
        return replace(decision, phase="wrong_bin")

    def finished(self, view: View) -> bool:
        retreat = self.notes.get("retreat_at")
        return (retreat is not None and self.steps - retreat >= 6) or self.steps > 200

    def failed_as_intended(self, final: View, trace: list[View]) -> bool:
        return "retreat_at" in self.notes and self.scene.cell_of(final.can[:2]) == self.notes["cell"]


class Miss(FailureBehaviour):
    """Line up beside the can instead of over it, grasp air, then wander over the bins and give up."""

    def setup(self):
        angle = self.rng.uniform(-0.5, 0.5) + self.rng.choice([0.0, np.pi])  # mostly along x, off the finger axis
        self.notes["offset"] = self.rng.uniform(0.045, 0.065) * np.array([np.cos(angle), np.sin(angle)])
        self.notes["wander"] = [
            np.array([self.rng.uniform(-0.05, 0.25), self.rng.uniform(-0.4, 0.4), self.rng.uniform(0.95, 1.08)])
            for _ in range(int(self.rng.integers(1, 3)))
        ]

    def act(self, view: View) -> Decision:
        self.steps += 1
        if "closed_at" not in self.notes:
            fake = View(view.eef, view.eef_quat, view.can + np.array([*self.notes["offset"], 0.0]), view.opening)
            decision = decide(fake, self.scene, self.style)
            if view.opening < OPENING_EMPTY or (decision.phase == "reopen"):
                self.notes["closed_at"] = self.steps
            else:
                return replace(decision, phase="miss")
        goals = self.notes["wander"]
        leg = min((self.steps - self.notes["closed_at"]) // WANDER_LEG, len(goals) - 1)
        return Decision(goals[leg], 1.0, "wander")

    def finished(self, view: View) -> bool:
        closed = self.notes.get("closed_at")
        return (closed is not None and self.steps - closed >= WANDER_LEG * len(self.notes["wander"])) or self.steps > 200

    def failed_as_intended(self, final: View, trace: list[View]) -> bool:
        return "closed_at" in self.notes and max(v.can[2] for v in trace) < CAN_REST_Z + 0.03


def outside_bins(xy: np.ndarray, margin: float) -> bool:
    """True when `xy` lies outside both bins' footprints by more than `margin`."""
    for box in (BIN1_XY, BIN2_XY):
        if np.all((xy > box[:, 0] - margin) & (xy < box[:, 1] + margin)):
            return False
    return True


@dataclass(frozen=True)
class FailureSpec:
    behaviour: type[FailureBehaviour]
    progress: str  # "grasp" or "carry": which progress measure the fork threshold is on
    window: tuple[float, float]  # the fork threshold u is drawn uniformly in this range


FAILURES: dict[str, FailureSpec] = {
    "toss": FailureSpec(Toss, "carry", (0.5, 1.6)),
    "drop": FailureSpec(Drop, "carry", (1.15, 1.6)),
    "wrong_bin": FailureSpec(WrongBin, "carry", (0.6, 1.5)),
    "miss": FailureSpec(Miss, "grasp", (0.3, 0.85)),
}


def progress(kind: str, view: View, scene: Scene, start: Start) -> float | None:
    """The progress measure a failure mode's fork threshold is on."""
    return grasp_progress(view, start) if kind == "grasp" else carry_progress(view, scene, start)
