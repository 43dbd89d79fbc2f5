"""The paper's planner-based controllers as policies over the environment's actions.

:class:`ControllerPolicy` runs IBVS or hybrid (:func:`vfopt.control.make_controller`) on
what the environment observed, and answers with the environment's action closest to the
motion the controller chose (:func:`vfopt.envs.actions.nearest_action`), so learned and
planned control are compared on the same actions, the same hand and the same faults.

How: after each step the environment keeps every control period's feedback
(:attr:`VFHandEnv.feedback`, the measurement last). The policy replays them through the
controller's ``step``, so the controller follows the executed motion as if it had sent
it (its own commands are dropped), sees the move end, then the fresh measurement, and
decides. The decision is read from the controller's state: the
:class:`~vfopt.control.motion.MotionProgress` it began (``state.progress``, the field
both IBVS and hybrid keep it in). Where the controller has not decided (no fresh frame,
the marker not seen) the answer is ``measure``. When the controller's verdict is final
(reached, stalled, lost marker, a cap) the policy says so (:attr:`finished`) and answers
None; an evaluation ends the episode there, as :func:`vfopt.execution.run` would.

One step of the (non-period) environment runs its action to the end without a frame,
and the controller, replaying it, may have called its own motion over (its finger did not
start within ``still_s`` of where its own friction switch would have let it) while the
environment's still runs: the controller then waits for a frame for as long as the action
takes. Its frame timeout (``IbvsParams.frame_timeout_s``, 2 s: a camera that stopped) is
therefore raised by the environment's motion timeout; before, 18 of 30 episodes of the
random problems below (seed 77, ``mocap``) ended ``lost_marker`` with "no camera frame for
2 s", for IBVS and hybrid alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from vfopt.control import ControllerKind, make_controller
from vfopt.control.motion import MotionProgress
from vfopt.envs.actions import MEASURE, nearest_action
from vfopt.errors import ConfigError

if TYPE_CHECKING:
    import gymnasium

    from vfopt.control.base import Controller, Feedback
    from vfopt.control.servo_params import IbvsParams
    from vfopt.envs.hand_env import VFHandEnv
    from vfopt.planning.base import Budget, PlanResult
    from vfopt.problem import Problem

PAPER_SOLVER = ("wastar-smooth", {"epsilon": 2.0, "beta": 0.1})
"""Hybrid's planner by default: the paper's settings (``solvers/paper.toml``)."""


@dataclass
class ControllerPolicy:
    """IBVS or hybrid choosing among a :class:`VFHandEnv`'s discrete actions.

    Parameters
    ----------
    kind
        ``"ibvs"`` or ``"hybrid"`` (a :class:`~vfopt.control.ControllerKind`).
    solver, solver_params
        Hybrid's planner (default the paper's weighted A*, epsilon 2, beta 0.1).
    controller_options
        More keyword arguments of :func:`~vfopt.control.make_controller` (``ibvs=``,
        ``hybrid=`` parameters).

    Use: ``policy.reset(env)`` after each ``env.reset``, then ``policy.act(env)`` before
    each ``env.step``; None means the controller has finished (:attr:`finished`).
    """

    kind: ControllerKind | str
    solver: str = PAPER_SOLVER[0]
    solver_params: dict[str, Any] = field(default_factory=lambda: dict(PAPER_SOLVER[1]))
    controller_options: dict[str, Any] = field(default_factory=dict)
    plan: PlanResult | None = field(default=None, init=False)
    finished: str | None = field(default=None, init=False)
    """Why the controller finished (its verdict and message), or None while it runs."""
    _controller: Controller[Any] | None = field(default=None, init=False, repr=False)
    _state: Any = field(default=None, init=False, repr=False)
    _planner: Any = field(default=None, init=False, repr=False)
    _replayed: tuple[list[Feedback] | None, int | None] = field(default=(None, None), init=False, repr=False)

    def __post_init__(self) -> None:
        kind = self.kind if isinstance(self.kind, ControllerKind) else _kind(self.kind)
        if kind is ControllerKind.FEEDFORWARD:
            raise ConfigError("expected ibvs or hybrid (feedforward chooses no actions from feedback), "
                              "found feedforward", key="kind")
        self.kind = kind

    @property
    def name(self) -> str:
        assert isinstance(self.kind, ControllerKind)
        return self.kind.value

    def reset(self, env: gymnasium.Env[Any, Any], budget: Budget | None = None) -> None:
        """A new controller for the episode's problem (hybrid plans it first)."""
        raw = _raw(env)
        assert raw.problem is not None, "reset the environment first"
        self.plan = self._plan(raw.problem, budget) if self.kind is ControllerKind.HYBRID else None
        if self.plan is not None and not self.plan.success:
            self.finished = f"no plan: {self.plan.status.value}: {self.plan.message}"
            self._controller = None
            return
        assert isinstance(self.kind, ControllerKind)
        options = dict(self.controller_options)
        if not raw.period:  # a frame only where an action ends (see the module docstring)
            options["ibvs"] = _waiting_for_actions(options.get("ibvs"), self.kind)
        self._controller = make_controller(self.kind, raw.problem, plan=self.plan, camera=raw.vision_camera,
                                           layout=raw.layout, **options)
        self._state = None
        self._replayed = (None, None)
        self.finished = None

    def act(self, env: gymnasium.Env[Any, Any]) -> int | None:
        """The action for the next step (None: the controller has finished)."""
        raw = _raw(env)
        if self._controller is None or self.finished is not None:
            return None
        if self._replayed[0] is raw.feedback:  # asked again before the next step
            return self._replayed[1]
        action = self._replay(raw)
        self._replayed = (raw.feedback, action)
        return action

    def _replay(self, raw: VFHandEnv) -> int | None:
        assert self._controller is not None
        decided = None
        for feedback in raw.feedback:
            if self._state is None:
                self._state = self._controller.start(feedback)
            before = _progress(self._state)
            out = self._controller.step(self._state, feedback)
            self._state = out.state
            if out.verdict.final:
                self.finished = f"{out.verdict.value}: {out.message}"
                return None
            after = _progress(out.state)
            if after is not None and (before is None or after.motion is not before.motion):
                decided = after, feedback
                break  # a decision is made on the measurement, the last feedback
        if decided is None:
            return raw.actions.index(MEASURE)
        progress, feedback = decided
        motion = progress.motion
        driver = motion.driver
        angle = feedback.observation.theta(driver) if driver is not None else 0.0
        return nearest_action(raw.actions, motion, angle)

    def _plan(self, problem: Problem, budget: Budget | None) -> PlanResult:
        from vfopt.planning.base import Budget
        from vfopt.planning.registry import REGISTRY

        if self._planner is None:  # one planner for every episode: its lattice is built once
            self._planner = REGISTRY.create(self.solver, **self.solver_params)
        result: PlanResult = self._planner.solve(problem, budget or Budget(time_s=30.0))
        return result


def _kind(name: str) -> ControllerKind:
    try:
        return ControllerKind(name)
    except ValueError:
        raise ConfigError(f"expected ibvs or hybrid, found {name!r}", key="kind") from None


def _raw(env: gymnasium.Env[Any, Any]) -> VFHandEnv:
    from vfopt.envs.hand_env import VFHandEnv

    raw = env.unwrapped
    if not isinstance(raw, VFHandEnv) or raw.continuous or raw.period:
        raise ConfigError(f"expected a discrete VFHandEnv (vfopt/VFHand-v0), found {type(raw).__name__}", key="env")
    return raw


def _waiting_for_actions(params: IbvsParams | None, kind: ControllerKind) -> IbvsParams:
    """The servo's parameters (the controller's own by default) with a frame timeout that outlasts an action."""
    from vfopt.control.hybrid import HYBRID_SERVO
    from vfopt.control.servo_params import IbvsParams
    from vfopt.envs.hand_env import MOTION_TIMEOUT_S

    if params is None:
        params = HYBRID_SERVO if kind is ControllerKind.HYBRID else IbvsParams()
    return replace(params, frame_timeout_s=params.frame_timeout_s + MOTION_TIMEOUT_S)


def _progress(state: object) -> MotionProgress | None:
    progress = getattr(state, "progress", None)
    return progress if isinstance(progress, MotionProgress) else None
