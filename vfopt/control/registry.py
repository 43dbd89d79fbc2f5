"""Controllers by name: the package's (one per :class:`~vfopt.control.ControllerKind`) and
the plugins' (entry points ``vfopt.controllers``, docs/extending.md).

A controller is made from what ``vfopt run`` knows when it makes one, a
:class:`ControllerInputs`; ``CONTROLLERS.get("hybrid").factory(inputs)`` is the same
controller as ``make_controller("hybrid", ...)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

from vfopt.control import Controller, ControllerKind, make_controller
from vfopt.plugins import Catalog, Group

if TYPE_CHECKING:
    from vfopt.control.ibvs import IbvsParams
    from vfopt.planning.base import PlanResult
    from vfopt.problem import Problem
    from vfopt.trajectory import Trajectory


@dataclass(frozen=True, slots=True)
class ControllerInputs:
    """What a controller is made from.

    Parameters
    ----------
    problem
        The problem to execute (its believed model, goal and tolerances).
    plan
        The plan, or None (no plan was made: the controller's spec says ``needs_plan=False``).
    trajectory
        The refined trajectory (``--refine``), or None.
    servo
        The visual servo's parameters as the command line set them (``--roll-at``...), for
        controllers built on :mod:`vfopt.control.ibvs`; None for feedforward. Others may ignore it.
    """

    problem: Problem
    plan: PlanResult | None = None
    trajectory: Trajectory | None = None
    servo: IbvsParams | None = None


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """A controller the registry can make.

    Parameters
    ----------
    name
        Its ``--controller`` name.
    summary
        One line for ``vfopt run --help``.
    factory
        ``factory(inputs: ControllerInputs) -> Controller``: a fresh controller per run.
    needs_plan
        Whether ``vfopt run`` must plan first (False: the controller starts from the
        problem alone, as ``ibvs`` does).
    """

    name: str
    summary: str
    factory: Callable[[ControllerInputs], Controller[Any]]
    needs_plan: bool = True


SUMMARIES = {
    ControllerKind.FEEDFORWARD: "open loop: the plan (or trajectory) as timed finger motions",
    ControllerKind.IBVS: "image-based visual servoing on the marker, no plan (section V)",
    ControllerKind.HYBRID: "the plan's intermediate goals tracked by IBVS (section V)",
    ControllerKind.REPLAN: "the planner in the loop: replans from the measured state, on the object size it estimates",
}
"""One line per built-in controller; a kind without one is listed with its name only."""


def _builtin(kind: ControllerKind, inputs: ControllerInputs) -> Controller[Any]:
    return make_controller(kind, inputs.problem, plan=inputs.plan, trajectory=inputs.trajectory, ibvs=inputs.servo)


def builtin_specs() -> list[ControllerSpec]:
    """One spec per :class:`ControllerKind`, in its order."""
    return [
        ControllerSpec(kind.value, SUMMARIES.get(kind, kind.value), partial(_builtin, kind), kind.needs_plan)
        for kind in ControllerKind
    ]


CONTROLLERS: Catalog[ControllerSpec] = Catalog("controller", ControllerSpec, builtin_specs(), Group.CONTROLLERS)
"""The controllers of ``vfopt run --controller``: the built-ins, then the plugins'."""
