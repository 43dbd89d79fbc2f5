"""Controllers of the VF hand (paper sections IV-V): pure, observation in, command out.

- :mod:`~vfopt.control.base`: the :class:`Controller` protocol, :class:`Feedback`, :class:`Verdict`;
- :mod:`~vfopt.control.motion`: the motion primitives (friction, then one finger driven);
- :mod:`~vfopt.control.segments`: a plan or a trajectory as runs of one action;
- :mod:`~vfopt.control.feedforward`: open-loop execution of a plan or trajectory;
- :mod:`~vfopt.control.slides`: the slides the believed model offers at a measured state, and the choice of one;
- the visual servo: :mod:`~vfopt.control.servo` (the loop and the narrow interface the servo
  controllers share), :mod:`~vfopt.control.servo_params`, :mod:`~vfopt.control.servo_state`
  (targets, measurements, the :class:`~vfopt.control.servo_state.Decision`),
  :mod:`~vfopt.control.servo_core` (measuring, sizing slides), :mod:`~vfopt.control.law`
  (the position law), :mod:`~vfopt.control.orientation` (where to roll),
  :mod:`~vfopt.control.recovery` (routes and escapes out of dead ends);
- :mod:`~vfopt.control.ibvs`: image-based visual servoing, v_ref = -lambda L^+ e;
- :mod:`~vfopt.control.hybrid`: the plan's intermediate goals fed to IBVS;
- :mod:`~vfopt.control.replan`: the planner in the loop, on a model adapted online
  (:mod:`~vfopt.control.estimate`: the object's size from camera, encoders and chain);
- :mod:`~vfopt.control.slip`: the sticking contact's creep, learnt from measured slides.

:func:`make_controller` builds any of them by :class:`ControllerKind`.
"""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING, Any

from vfopt.control.base import Controller, ControlOutput, Feedback, Verdict, goal_configuration
from vfopt.errors import ConfigError

if TYPE_CHECKING:
    from vfopt.control.hybrid import HybridParams
    from vfopt.control.ibvs import IbvsParams
    from vfopt.control.replan import ReplanParams
    from vfopt.planning.base import PlanResult
    from vfopt.problem import Problem
    from vfopt.trajectory import Trajectory
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout

__all__ = [
    "ControlOutput",
    "Controller",
    "ControllerKind",
    "Feedback",
    "Verdict",
    "goal_configuration",
    "make_controller",
]


class ControllerKind(enum.Enum):
    FEEDFORWARD = "feedforward"
    IBVS = "ibvs"
    HYBRID = "hybrid"
    REPLAN = "replan"

    @property
    def needs_plan(self) -> bool:
        return self is not ControllerKind.IBVS


def make_controller(
    kind: ControllerKind | str,
    problem: Problem,
    *,
    plan: PlanResult | None = None,
    trajectory: Trajectory | None = None,
    ibvs: IbvsParams | None = None,
    hybrid: HybridParams | None = None,
    camera: Camera | None = None,
    layout: MarkerLayout | None = None,
    replan: ReplanParams | None = None,
) -> Controller[Any]:
    """A controller of ``kind`` for ``problem``.

    Feedforward and hybrid need a ``plan`` or a ``trajectory`` (a refined one takes
    precedence); replan needs a ``plan`` (the offline one it starts from). Feedforward
    executes a plan through its time-parametrisation
    (:func:`vfopt.optimize.timing.time_parametrize`, when that module is installed), or
    segment by segment otherwise. Raises :class:`ConfigError` for an unknown kind or a
    missing plan.
    """
    if not isinstance(kind, ControllerKind):
        try:
            kind = ControllerKind(kind)
        except ValueError:
            names = ", ".join(k.value for k in ControllerKind)
            raise ConfigError(f"expected a controller among {names}, found {kind!r}", key="controller") from None
    if kind is ControllerKind.IBVS:
        from vfopt.control.ibvs import Ibvs

        return Ibvs.for_problem(problem, ibvs, camera, layout)
    if plan is None and trajectory is None:
        raise ConfigError(f"expected a plan or a trajectory for the {kind.value} controller, found neither")
    if kind is ControllerKind.REPLAN:
        from vfopt.control.replan import Replan

        if plan is None:
            raise ConfigError("expected a plan for the replan controller (the offline plan it starts from), found none")
        return Replan.from_plan(plan, problem, ibvs, replan, hybrid, camera, layout)
    if kind is ControllerKind.HYBRID:
        from vfopt.control.hybrid import Hybrid

        if trajectory is not None:
            return Hybrid.from_trajectory(trajectory, problem, ibvs, hybrid, camera, layout)
        assert plan is not None
        return Hybrid.from_plan(plan, problem, ibvs, hybrid, camera, layout)
    from vfopt.control.feedforward import Feedforward

    if trajectory is None:
        assert plan is not None
        timed = _time_parametrized(problem, plan)
        if timed is None:
            return Feedforward.from_plan(plan, problem)
        trajectory = timed
    return Feedforward.from_trajectory(trajectory, problem)


def _time_parametrized(problem: Problem, plan: PlanResult) -> Trajectory | None:
    try:
        from vfopt.optimize.timing import time_parametrize
    except ImportError:  # the optimize package is not part of this install
        return None
    return time_parametrize(problem, plan)
