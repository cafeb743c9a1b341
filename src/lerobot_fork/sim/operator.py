"""A model of a person teleoperating PickPlaceCan with a SpaceMouse at 20 Hz: the `operator` demonstrator family.

Pure numpy, like `expert`: it reads robomimic low-dim observations and returns 7-D OSC_POSE delta actions.
What it decides follows observed quantities (the task phase comes from `expert.decide` on the current
observation: hover, descend, close, lift, carry, lower, release), so a policy can learn it. How it moves is its
own, and differs from the scripted expert's proportional controller in structure:

- sub-movements: every new intent is planned as minimum-jerk segments (bell-shaped speed) toward intermediate
  targets; approach and carry paths curve through a via-point on the attempt's side; a segment aims past its
  goal by an overshoot and a short correction segment comes back;
- speed varies within the attempt: each segment draws its own peak speed around the attempt's;
- temporally correlated command noise: an Ornstein-Uhlenbeck drift on the translation (a hand's slow error),
  instead of white noise;
- hesitation pauses: at decision points (before descending, closing, lifting, lowering, releasing) the
  operator sometimes holds still for a few to ~20 frames, commanding only the drift's small residue;
- occasional regrasp: once holding, it sometimes lets go and closes again before lifting.

Failure modes of its own (`OPERATOR_FAILURES`), each taking over at a progress threshold like the scripted
ones: `toss` (swing the held can out of the workspace and let go), `knock` (come in low beside the can and sweep
through it before any grasp), `dropback` (lift, then open over the start bin: the can falls back),
`hesitate` (stop short during the approach, then wander slowly and give up).
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from lerobot_fork.sim import expert as ex

STEP_LEAD = 1  # the command aims at the reference this many steps ahead
OSC_METRES_PER_UNIT = 0.05  # OSC_POSE: a translation action of 1 asks for 5 cm in one step
MIN_SEGMENT_STEPS = 5
PAUSE_PHASES = ("descend", "close", "lift", "lower", "release")  # decision points where a person may hesitate
OPERATOR_FAILURE_MODES = ("toss", "knock", "dropback", "hesitate")


@dataclass(frozen=True)
class OperatorStyle:
    """One attempt's operator (drawn per attempt, fixed within it). Heights and the placement point as the
    scripted Style; `noise` / `rot_noise` are the drift's stationary std (used to tell commands apart)."""

    peak_speed: float = 0.030  # m per step at the peak of a sub-movement (~0.6 m/s)
    speed_jitter: float = 0.25  # log-normal std of the per-segment peak speed
    side: float = 1.0  # +1 / -1: which side approach and carry paths curve to
    curve: float = 0.25  # lateral via-point offset, as a fraction of the segment's xy length
    overshoot: float = 0.08  # a segment aims this fraction of its length past the goal, then corrects
    gain: float = 12.0  # tracking gain of the command toward the reference
    noise: float = 0.06  # std of the translation drift (action units)
    drift_tau: float = 8.0  # correlation time of the drift, in steps
    rot_noise: float = 0.015  # std of white rotation noise
    pause_prob: float = 0.3  # chance to hesitate at each decision point
    pause_steps: tuple[int, int] = (4, 18)  # hesitation length range
    regrasp_prob: float = 0.15  # chance to let go once and close again before lifting
    hover: float = 0.09
    grasp_dz: float = 0.0
    carry_z: float = 1.04
    release_z: float = 0.94
    place_offset: tuple[float, float] = (0.0, 0.0)
    retreat_z: float = 1.05

    @classmethod
    def draw(cls, rng: np.random.Generator) -> OperatorStyle:
        values = {}
        for name, spec in STYLE_RANGES.items():
            if name == "side":
                values[name] = float(rng.choice(spec))
            elif name == "place_offset":
                values[name] = (float(rng.uniform(*spec)), float(rng.uniform(*spec)))
            elif isinstance(spec, list):
                values[name] = float(rng.uniform(*spec))
            else:
                values[name] = spec
        return cls(**values)

    def settings(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    def as_scripted(self) -> ex.Style:
        """The heights and placement point in the form `expert.decide` reads."""
        return ex.Style(hover=self.hover, grasp_dz=self.grasp_dz, carry_z=self.carry_z, release_z=self.release_z,
                        place_offset=self.place_offset, retreat_z=self.retreat_z, noise=self.noise,
                        rot_noise=self.rot_noise)


# What OperatorStyle.draw draws, in this order (a [low, high] range is uniform; a constant stays fixed). Recorded in
# generated files' generator attributes.
STYLE_RANGES = {
    "peak_speed": [0.05, 0.075], "speed_jitter": [0.2, 0.42], "side": [-1.0, 1.0], "curve": [0.1, 0.25],
    "overshoot": [0.03, 0.15], "gain": [10.0, 15.0], "noise": [0.065, 0.135], "drift_tau": [5.0, 15.0],
    "rot_noise": [0.01, 0.02], "pause_prob": [0.175, 0.4], "regrasp_prob": 0.15, "hover": [0.07, 0.11],
    "grasp_dz": [-0.012, 0.0], "carry_z": [1.0, 1.08], "release_z": [0.92, 0.96], "place_offset": [-0.02, 0.02],
    "retreat_z": [1.02, 1.10],
}


def min_jerk(tau: float) -> float:
    """Minimum-jerk position profile s(tau) on [0, 1] (Flash & Hogan): zero speed and acceleration at both ends.

    >>> [round(min_jerk(t), 3) for t in (0.0, 0.5, 1.0)]
    [0.0, 0.5, 1.0]
    """
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


@dataclass
class Intent:
    """What the operator wants now: a goal, the gripper, and how to get there."""

    phase: str
    goal: np.ndarray  # [3]
    grip: float
    curved: bool = False  # plan through a side via-point
    speed: float = 1.0  # scale of the peak speed
    exact: bool = True  # add overshoot + correction (False: straight to the goal)


@dataclass
class Operator:
    """The success operator (module doc). `act` is stateful: the current plan, pauses and drift."""

    scene: ex.Scene
    style: OperatorStyle
    rng: np.random.Generator  # plans and pauses
    noise_rng: np.random.Generator  # drift and rotation noise
    segments: list = field(default_factory=list)  # [(p0 [3], p1 [3], steps)]
    t: int = 0  # steps into the current segment
    planned: tuple | None = None  # (phase, goal) the plan was made for
    pause: int = 0  # hesitation steps left
    grip: float = -1.0  # gripper command in force (kept during a pause)
    drift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    regrasp: int = -1  # -1: not decided; 0: no regrasp; > 0: steps of letting go left; -2: done
    paused_at: set = field(default_factory=set)  # decision points already met
    steps: int = 0

    def intent(self, view: ex.View, obs: dict) -> Intent:
        """The success intent: expert.decide's phase and goal on this observation, plus the regrasp."""
        decision = ex.decide(view, self.scene, self.style.as_scripted())
        if decision.phase == "lift" and self.regrasp == -1:
            self.regrasp = int(self.rng.integers(5, 10)) if self.rng.random() < self.style.regrasp_prob else 0
        if self.regrasp > 0 and decision.phase in ("lift", "carry"):
            self.regrasp -= 1
            if self.regrasp == 0:
                self.regrasp = -2
            return Intent("regrasp", view.eef.copy(), -1.0, exact=False, speed=0.5)
        curved = decision.phase in ("approach", "carry")
        speed = {"descend": 0.6, "lower": 1.0, "carry": 1.3}.get(decision.phase, 1.0)
        return Intent(decision.phase, decision.goal, decision.grip, curved=curved, speed=speed)

    def act(self, view: ex.View, obs: dict) -> tuple[str, np.ndarray, np.ndarray]:
        """(phase, noise-free command [7], action [7]) for this observation."""
        self.steps += 1
        want = self.intent(view, obs)
        return self.follow(view, want)

    def follow(self, view: ex.View, want: Intent) -> tuple[str, np.ndarray, np.ndarray]:
        new_phase = self.planned is None or want.phase != self.planned[0]
        moved = self.planned is not None and np.linalg.norm(want.goal - self.planned[1]) > 0.03
        if new_phase or moved:
            if new_phase and want.phase in PAUSE_PHASES and want.phase not in self.paused_at:
                self.paused_at.add(want.phase)  # a person hesitates at a decision the first time it comes
                if self.rng.random() < self.style.pause_prob:
                    self.pause = int(self.rng.integers(*self.style.pause_steps))
            self._plan(view.eef, want)
        phase = want.phase
        if self.pause > 0:  # hold still, gripper as it was
            self.pause -= 1
            ref, phase = view.eef.copy(), "pause"
            feed = np.zeros(3)
        else:
            self.grip = want.grip
            ref = self._reference(STEP_LEAD)
            feed = (ref - self._reference(STEP_LEAD - 1)) / OSC_METRES_PER_UNIT  # the reference's own speed
            self.t += 1
        cmd = np.zeros(7)
        cmd[:3] = np.clip(feed + self.style.gain * (ref - view.eef), -1.0, 1.0)
        cmd[3:6] = np.clip(ex.ROT_GAIN * ex.quat_error_axisangle(ex.DOWN_QUAT, view.eef_quat), -ex.ROT_CLIP,
                           ex.ROT_CLIP)
        cmd[6] = self.grip
        keep = np.exp(-1.0 / self.style.drift_tau)
        self.drift = keep * self.drift + self.style.noise * np.sqrt(1.0 - keep**2) * self.noise_rng.normal(size=3)
        action = cmd.copy()
        action[:3] += self.drift
        action[3:6] += self.noise_rng.normal(0.0, self.style.rot_noise, 3)
        return phase, cmd, np.clip(action, -1.0, 1.0)

    def _plan(self, eef: np.ndarray, want: Intent) -> None:
        """Minimum-jerk segments from `eef` to the goal: through a side via-point when curved, past the goal by
        the overshoot and back when exact."""
        goal = np.asarray(want.goal, dtype=np.float64)
        points = [eef.copy()]
        delta = goal - eef
        span = float(np.linalg.norm(delta[:2]))
        if want.curved and span > 0.06:
            normal = np.array([-delta[1], delta[0], 0.0]) / span  # [3] horizontal, left of the movement
            via = eef + 0.5 * delta + self.style.side * self.style.curve * span * normal
            via[2] = max(via[2], goal[2], eef[2])  # a person lifts over, not through
            points.append(via)
        length = float(np.linalg.norm(delta))
        if want.exact and length > 0.04:
            direction = (goal - points[-1]) / max(np.linalg.norm(goal - points[-1]), 1e-9)
            points.append(goal + self.style.overshoot * length * direction)
        points.append(goal)
        self.segments = []
        for a, b in itertools.pairwise(points):
            peak = self.style.peak_speed * want.speed * float(np.exp(self.rng.normal(0.0, self.style.speed_jitter)))
            steps = max(MIN_SEGMENT_STEPS, int(np.ceil(1.875 * np.linalg.norm(b - a) / peak)))  # min-jerk peak
            self.segments.append((a, b, steps))
        self.t = 0
        self.planned = (want.phase, goal.copy())

    def _reference(self, lead: int) -> np.ndarray:
        t = self.t + lead
        for a, b, steps in self.segments:
            if t < steps:
                return a + (b - a) * min_jerk(t / steps)
            t -= steps
        return self.segments[-1][1].copy()

    def shadow(self) -> Operator:
        """A copy that goes on as the success operator would (for the command fork)."""
        return copy.deepcopy(self)


# ---------------------------------------------------------------- failure behaviours


@dataclass
class OperatorFailure(Operator):
    """A failure: the success operator until the fork, then `failure_intent`. `notes` hold its own draws."""

    notes: dict = field(default_factory=dict)
    since: int = 0  # steps since the fork
    start_can: np.ndarray | None = None

    @classmethod
    def take_over(cls, operator: Operator, behaviour_rng: np.random.Generator, view: ex.View) -> OperatorFailure:
        state = {k: copy.deepcopy(v) for k, v in operator.__dict__.items()}
        failure = cls(**state)
        failure.rng = behaviour_rng
        failure.planned = None  # a new intent: plan afresh
        failure.pause = 0
        failure.start_can = view.can.copy()
        failure.setup(view)
        return failure

    def setup(self, view: ex.View) -> None:
        """Draw this failure's own choices."""

    def intent(self, view: ex.View, obs: dict) -> Intent:
        self.since += 1
        return self.failure_intent(view, obs)

    def failure_intent(self, view: ex.View, obs: dict) -> Intent:  # pragma: no cover - abstract
        raise NotImplementedError

    def finished(self, view: ex.View) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def failed_as_intended(self, final: ex.View, trace: list[ex.View]) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError


class OperatorToss(OperatorFailure):
    """Swing the held can fast toward a point past the bins' edge and let go once outside: it leaves."""

    def setup(self, view):
        side = self.rng.choice(["front", "left", "right"], p=[0.5, 0.25, 0.25])
        aims = {"front": np.array([-0.34, self.rng.uniform(-0.3, 0.3)]),
                "right": np.array([self.rng.uniform(-0.2, 0.1), -0.70]),
                "left": np.array([self.rng.uniform(-0.2, 0.1), 0.72])}
        self.notes.update(side=str(side), aim=aims[side], swing_z=float(self.rng.uniform(1.06, 1.16)),
                          tail=int(self.rng.integers(2, 6)))

    def failure_intent(self, view, obs):
        outside = ex.outside_bins(view.eef[:2], margin=0.03)
        if outside and "released_at" not in self.notes:
            self.notes["released_at"] = self.since
        if "released_at" in self.notes and "gone_at" not in self.notes and view.can[2] < ex.CAN_GONE_Z:
            self.notes["gone_at"] = self.since
        grip = -1.0 if "released_at" in self.notes else 1.0
        aim = self.notes["aim"]
        return Intent("toss", np.array([aim[0], aim[1], self.notes["swing_z"]]), grip, speed=2.0, exact=False)

    def finished(self, view):
        gone = self.notes.get("gone_at")
        return (gone is not None and self.since - gone >= self.notes["tail"]) or self.since > 120

    def failed_as_intended(self, final, trace):
        fallen = final.can[2] < ex.CAN_GONE_Z and not final.can_between_fingers
        return "gone_at" in self.notes and fallen and ex.outside_bins(final.can[:2], margin=0.0)


class OperatorKnock(OperatorFailure):
    """Come down beside the can at its height and sweep through it: the can is pushed over before any grasp."""

    def setup(self, view):
        to_centre = ex.BIN1_XY.mean(axis=1) - view.can[:2]  # [2] push into the open bin, not against a wall
        angle = float(np.arctan2(to_centre[1], to_centre[0]) + self.rng.uniform(-1.0, 1.0))
        self.notes["dir"] = np.array([np.cos(angle), np.sin(angle)])  # sweep direction in xy
        self.notes["height"] = float(self.rng.uniform(0.03, 0.05))  # above the can centre: it tips
        self.notes["hold"] = int(self.rng.integers(8, 16))

    def failure_intent(self, view, obs):
        d, z = self.notes["dir"], self.start_can[2] + self.notes["height"]
        before = self.start_can[:2] - 0.10 * d
        through = self.start_can[:2] + 0.20 * d
        self.notes["max_tilt"] = max(self.notes.get("max_tilt", 0.0), can_tilt(obs))
        if "swept_at" in self.notes:
            return Intent("knock_back", np.array([view.eef[0], view.eef[1], 1.02]), 1.0, exact=False, speed=0.6)
        if "lined_up" not in self.notes:
            goal = np.array([before[0], before[1], z])
            if np.linalg.norm(view.eef - goal) < 0.02:
                self.notes["lined_up"] = self.since
            if view.eef[2] > z + 0.05 and np.linalg.norm(view.eef[:2] - before) > 0.03:
                goal = np.array([before[0], before[1], max(view.eef[2], z + 0.06)])  # over the spot, then down
            return Intent("knock_line_up", goal, 1.0, exact=False)  # fingers shut: a blunt block
        if np.linalg.norm(view.eef[:2] - through) < 0.03 or self.since - self.notes["lined_up"] > 40:
            self.notes["swept_at"] = self.since
        return Intent("knock", np.array([through[0], through[1], z]), 1.0, exact=False, speed=2.0)

    def finished(self, view):
        swept = self.notes.get("swept_at")
        return (swept is not None and self.since - swept >= self.notes["hold"]) or self.since > 150

    def failed_as_intended(self, final, trace):
        lifted = max(v.can[2] for v in trace) > ex.CAN_REST_Z + 0.03
        moved = float(np.linalg.norm(final.can[:2] - self.start_can[:2]))
        return "swept_at" in self.notes and not lifted and (self.notes.get("max_tilt", 0.0) > 0.5 or moved > 0.03)


class OperatorDropback(OperatorFailure):
    """Having lifted the can a little, open over the start bin: it falls back; then hover and back off."""

    def setup(self, view):
        self.notes["wait"] = int(self.rng.integers(1, 6))
        self.notes["after"] = int(self.rng.integers(20, 32))

    def failure_intent(self, view, obs):
        if self.since <= self.notes["wait"]:
            return Intent("dropback_hold", view.eef.copy(), 1.0, exact=False)
        self.notes.setdefault("opened_at", self.since)
        goal = view.eef.copy() if self.since < self.notes["opened_at"] + 6 else np.array([view.eef[0], view.eef[1],
                                                                                          1.0])
        return Intent("dropback", goal, -1.0, exact=False, speed=0.5)

    def finished(self, view):
        opened = self.notes.get("opened_at")
        return (opened is not None and self.since - opened >= self.notes["after"]) or self.since > 120

    def failed_as_intended(self, final, trace):
        in_bin1 = bool(np.all((final.can[:2] > ex.BIN1_XY[:, 0]) & (final.can[:2] < ex.BIN1_XY[:, 1])))
        resting = final.can[2] < ex.CAN_REST_Z + 0.02 and not final.can_between_fingers
        return "opened_at" in self.notes and in_bin1 and resting


class OperatorHesitate(OperatorFailure):
    """Stop short during the approach, hold still, then wander slowly over the bins and give up."""

    def setup(self, view):
        self.notes["stop"] = int(self.rng.integers(8, 20))
        self.notes["wander"] = [
            np.array([self.rng.uniform(-0.05, 0.25), self.rng.uniform(-0.4, 0.4), self.rng.uniform(0.95, 1.08)])
            for _ in range(int(self.rng.integers(1, 4)))
        ]
        self.notes["leg"] = 0

    def failure_intent(self, view, obs):
        if self.since <= self.notes["stop"]:
            return Intent("hesitate", view.eef.copy() if self.since == 1 else self.planned[1], -1.0, exact=False)
        legs = self.notes["wander"]
        leg = self.notes["leg"]
        if np.linalg.norm(view.eef - legs[leg]) < 0.03 and leg < len(legs) - 1:
            leg = self.notes["leg"] = leg + 1
        elif np.linalg.norm(view.eef - legs[-1]) < 0.03:
            self.notes.setdefault("done_at", self.since)
        return Intent(f"wander{leg}", legs[leg], -1.0, curved=True, speed=0.6, exact=False)

    def finished(self, view):
        done = self.notes.get("done_at")
        return (done is not None and self.since - done >= 4) or self.since > 150

    def failed_as_intended(self, final, trace):
        return "done_at" in self.notes and max(v.can[2] for v in trace) < ex.CAN_REST_Z + 0.03


def can_tilt(obs: dict) -> float:
    """Angle (rad) between the can's axis and the vertical, from the can quaternion (robosuite 1.5 `object`
    order: to_eef pos 0-2, to_eef quat 3-6, pos 7-9, quat 10-13, xyzw)."""
    x, y, _, _ = np.asarray(obs["object"], dtype=np.float64)[10:14]
    up_z = 1.0 - 2.0 * (x * x + y * y)  # z component of the rotated z axis
    return float(np.arccos(np.clip(up_z, -1.0, 1.0)))


@dataclass(frozen=True)
class OperatorFailureSpec:
    behaviour: type[OperatorFailure]
    progress: str  # "grasp" or "carry" (expert.progress)
    window: tuple[float, float]


OPERATOR_FAILURES: dict[str, OperatorFailureSpec] = {
    "toss": OperatorFailureSpec(OperatorToss, "carry", (0.6, 1.5)),
    "knock": OperatorFailureSpec(OperatorKnock, "grasp", (0.4, 0.85)),
    "dropback": OperatorFailureSpec(OperatorDropback, "carry", (0.45, 0.95)),
    "hesitate": OperatorFailureSpec(OperatorHesitate, "grasp", (0.3, 0.8)),
}


def make_operator(scene: ex.Scene, rng: np.random.Generator) -> Operator:
    style = OperatorStyle.draw(rng)
    return Operator(scene, style, np.random.default_rng(rng.integers(2**63)), np.random.default_rng(rng.integers(2**63)))


def with_style(operator: Operator, **changes) -> Operator:
    return replace(operator, style=replace(operator.style, **changes))
