"""Run one demonstration attempt of the scripted expert in PickPlaceCan and record it as RoboMimic stores a
demo: states, actions, rewards, dones, obs and next_obs, plus where the fork falls in this attempt."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_fork.sim import expert as ex
from lerobot_fork.sim.robosuite_can import LOWDIM_KEYS, is_success, lowdim_obs, reset_to, sim_state

SUCCESS = "success"
FAILURE = "failure"


@dataclass(frozen=True)
class ForkPlan:
    """Where a pair forks: the failure mode and the threshold `u` on that mode's progress measure."""

    mode: str  # one of the family's failure modes (expert.FAILURES, operator.OPERATOR_FAILURES)
    threshold: float  # u: the fork is the first step whose progress reaches u
    family: str = "scripted"  # scripted | operator

    @property
    def spec(self):
        return family_failures(self.family)[self.mode]


FAMILIES = ("scripted", "operator")


def family_failures(family: str) -> dict:
    """{mode: spec (behaviour, progress kind, fork window)} of a demonstrator family."""
    if family == "scripted":
        return ex.FAILURES
    if family == "operator":
        from lerobot_fork.sim.operator import OPERATOR_FAILURES

        return OPERATOR_FAILURES
    raise ValueError(f"unknown demonstrator family {family!r}; known: {', '.join(FAMILIES)}")


@dataclass
class Attempt:
    """One recorded attempt (a RoboMimic demo) and what it did."""

    role: str  # SUCCESS or FAILURE
    states: np.ndarray  # [T, S] simulator state before each action
    actions: np.ndarray  # [T, 7]
    rewards: np.ndarray  # [T] sparse: 1.0 where the task is solved after the action
    dones: np.ndarray  # [T] 1 at the last step of a success
    obs: dict[str, np.ndarray]  # key -> [T, d] observation before each action
    next_obs: dict[str, np.ndarray]  # key -> [T, d] observation after each action
    fork: int  # step whose progress first reaches the plan's threshold (-1: never)
    command_fork: int  # failure: first step from `fork` on whose noise-free command differs from the expert's
    #                    at the same observation (expert.commands_differ); success: = fork; -1: never
    failure_mode: str  # "" for successes
    behaved: bool  # a success that ends solved / a failure that failed as its mode intends
    timed_out: bool
    phases: list[str] = field(default_factory=list)  # the expert's phase name per step (diagnostics only)
    notes: dict = field(default_factory=dict)  # the failure behaviour's own draws (diagnostics only)

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])


def run_attempt(
    env,
    init_state: np.ndarray,
    scene: ex.Scene,
    plan: ForkPlan,
    rng: np.random.Generator,
    *,
    role: str,
    max_steps: int = 350,
) -> Attempt:
    """Run the expert from `init_state`. A success follows `decide` throughout and stops a few steps after the
    task is solved; a failure switches to the plan's failure behaviour at its fork and stops when that ends.
    The fork step is recorded in both roles from the same progress threshold; a failure also records where its
    commands first leave the expert's (`command_fork`: the behaviour switch can be invisible for a while, e.g.
    wrong_bin lifts like the expert, and a miss's re-aim changes nothing while the position command is
    clipped at the attempt's speed)."""
    style = ex.Style.draw(rng)
    extra_after_success = int(rng.integers(1, 6))
    behaviour_rng = np.random.default_rng(rng.integers(2**63))
    obs = lowdim_obs(reset_to(env, init_state))
    start = ex.Start.from_view(ex.View.from_obs(obs))
    spec = plan.spec

    rec, trace = _Recording(), []
    fork, command_fork, behaviour, timed_out = -1, -1, None, True
    for t in range(max_steps):
        view = ex.View.from_obs(obs)
        trace.append(view)
        if fork < 0:
            progress = ex.progress(spec.progress, view, scene, start)
            if progress is not None and progress >= plan.threshold:
                fork = t
                if role == FAILURE:
                    behaviour = spec.behaviour(scene, style, behaviour_rng)
        if behaviour is not None:
            decision = behaviour.act(view)
            action = ex.to_action(view, decision, behaviour.style, rng)
            if command_fork < 0:
                expert_cmd = ex.command(view, ex.decide(view, scene, style), style)
                if ex.commands_differ(ex.command(view, decision, behaviour.style), expert_cmd, style):
                    command_fork = t
        else:
            decision = ex.decide(view, scene, style)
            action = ex.to_action(view, decision, style, rng)
        obs = rec.step(env, obs, action, decision.phase, t)
        if role == SUCCESS and rec.solved_at is not None and t >= rec.solved_at + extra_after_success:
            timed_out = False
            break
        if behaviour is not None and behaviour.finished(ex.View.from_obs(obs)):
            timed_out = False
            break

    final = ex.View.from_obs(obs)
    return rec.attempt(env, role=role, plan=plan, fork=fork, command_fork=command_fork, timed_out=timed_out,
                       failed_as_intended=lambda: behaviour is not None
                       and behaviour.failed_as_intended(final, trace + [final]),
                       notes=behaviour.notes if behaviour else {})


def run_operator_attempt(
    env,
    init_state: np.ndarray,
    scene: ex.Scene,
    plan: ForkPlan,
    rng: np.random.Generator,
    *,
    role: str,
    max_steps: int = 300,
) -> Attempt:
    """`run_attempt` for the operator family (sim/operator.py): the success operator throughout, or until the
    failure's fork, where the mode's OperatorFailure takes over from the operator's state. The command fork is
    the first step from the fork on whose noise-free command differs from that of a copy of the success operator
    that goes on from the fork on the same observations (expert.commands_differ with the drift's std)."""
    from lerobot_fork.sim import operator as op

    operator = op.make_operator(scene, rng)
    extra_after_success = int(rng.integers(1, 6))
    behaviour_rng = np.random.default_rng(rng.integers(2**63))
    obs = lowdim_obs(reset_to(env, init_state))
    start = ex.Start.from_view(ex.View.from_obs(obs))
    spec = op.OPERATOR_FAILURES[plan.mode]
    tolerance = operator.style.as_scripted()

    rec, trace = _Recording(), []
    fork, command_fork, shadow, timed_out = -1, -1, None, True
    for t in range(max_steps):
        view = ex.View.from_obs(obs)
        trace.append(view)
        if fork < 0:
            progress = ex.progress(spec.progress, view, scene, start)
            if progress is not None and progress >= plan.threshold:
                fork = t
                if role == FAILURE:
                    shadow = operator.shadow()
                    operator = spec.behaviour.take_over(operator, behaviour_rng, view)
        phase, cmd, action = operator.act(view, obs)
        if shadow is not None and command_fork < 0:
            _, expert_cmd, _ = shadow.act(view, obs)
            if ex.commands_differ(cmd, expert_cmd, tolerance):
                command_fork = t
        obs = rec.step(env, obs, action, phase, t)
        if role == SUCCESS and rec.solved_at is not None and t >= rec.solved_at + extra_after_success:
            timed_out = False
            break
        if shadow is not None and operator.finished(ex.View.from_obs(obs)):
            timed_out = False
            break

    final = ex.View.from_obs(obs)
    return rec.attempt(env, role=role, plan=plan, fork=fork, command_fork=command_fork, timed_out=timed_out,
                       failed_as_intended=lambda: shadow is not None
                       and operator.failed_as_intended(final, trace + [final]),
                       notes=getattr(operator, "notes", {}))


class _Recording:
    """What an attempt records step by step as RoboMimic stores a demo (both families)."""

    def __init__(self):
        self.states, self.actions, self.rewards, self.obs, self.next_obs, self.phases = [], [], [], [], [], []
        self.solved_at: int | None = None

    def step(self, env, obs: dict, action: np.ndarray, phase: str, t: int) -> dict:
        """Record the state and observation before `action`, step the env, record the outcome; -> next obs."""
        self.states.append(sim_state(env))
        self.obs.append(obs)
        self.actions.append(action)
        self.phases.append(phase)
        obs = lowdim_obs(env.step(action)[0])
        self.next_obs.append(obs)
        solved = is_success(env)
        self.rewards.append(1.0 if solved else 0.0)
        if solved and self.solved_at is None:
            self.solved_at = t
        return obs

    def attempt(self, env, *, role, plan, fork, command_fork, timed_out, failed_as_intended, notes) -> Attempt:
        """The Attempt: a success behaved if it ends solved, a failure if it never scored and
        `failed_as_intended()`."""
        rewards = np.asarray(self.rewards)  # [T]
        if role == SUCCESS:
            behaved = not timed_out and bool(rewards[-1] > 0) and is_success(env)
        else:
            behaved = not timed_out and not rewards.any() and failed_as_intended()
        dones = np.zeros(len(self.actions), dtype=np.int64)  # [T]
        if role == SUCCESS:
            dones[-1] = 1
        return Attempt(
            role=role, states=np.stack(self.states), actions=np.stack(self.actions), rewards=rewards, dones=dones,
            obs={k: np.stack([o[k] for o in self.obs]) for k in LOWDIM_KEYS},
            next_obs={k: np.stack([o[k] for o in self.next_obs]) for k in LOWDIM_KEYS},
            fork=fork, command_fork=fork if role == SUCCESS else command_fork,
            failure_mode=plan.mode if role == FAILURE else "", behaved=bool(behaved), timed_out=timed_out,
            phases=self.phases, notes={k: v for k, v in notes.items() if isinstance(v, (int, float, str))},
        )
