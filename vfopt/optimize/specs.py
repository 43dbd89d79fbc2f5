"""Registry entries of the optimization planners: ``sequence-nlp`` and ``minlp``.

The registry imports this module at start-up, so it imports neither CasADi nor the
planners: the factories import the planner classes when a planner is made, and
``available()`` imports CasADi only when asked.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vfopt.optimize.objective import ObjectiveKind
from vfopt.planning.specs import ParamSpec, SolverSpec

if TYPE_CHECKING:
    from vfopt.planning.base import Planner


def _available_ipopt() -> str | None:
    from vfopt.optimize.refine import available

    return available("ipopt")


def _available_bonmin() -> str | None:
    why = _available_ipopt()
    if why is not None:
        return why
    import casadi

    if not casadi.has_nlpsol("bonmin"):
        return "this CasADi install has no bonmin plugin: pip install 'vfopt[optimize]' (casadi wheels include it)"
    return None


def _sequence_nlp(**params: object) -> Planner:
    from vfopt.optimize.planners import SequenceNlpPlanner

    return SequenceNlpPlanner(**params)  # type: ignore[arg-type]


def _minlp(**params: object) -> Planner:
    from vfopt.optimize.planners import MinlpPlanner

    return MinlpPlanner(**params)  # type: ignore[arg-type]


def solver_specs() -> list[SolverSpec]:
    """The registry entries of the optimization planners (no CasADi import here)."""

    objective = ParamSpec(
        "objective", str, "time", "what the refinement NLP minimises (time, length or smooth presets)",
        choices=tuple(k.value for k in ObjectiveKind),
    )
    switch_cost = ParamSpec(
        "switch_cost_cm", float, 1.0, "cost of one friction switch, in cm of slide, when ranking sequences", 0.0
    )
    knots = ParamSpec("slide_knots", int, 12, "knot intervals per slide segment in the NLP", 2, 100)
    nlp_solver = ParamSpec(
        "nlp_solver", str, "ipopt", "NLP solver of the refinement", choices=("ipopt", "sqpmethod", "sqpmethod+ipopt")
    )
    step = ParamSpec("step_cm", float, 0.1, "lattice step of the plan's waypoints", 0.0, 5.0, True)
    return [
        SolverSpec(
            "sequence-nlp",
            "mode-sequence enumeration with reachability pruning, then trajectory NLPs (CasADi/IPOPT)",
            _sequence_nlp,
            (
                objective,
                ParamSpec("max_segments", int, 6, "longest mode sequence enumerated", 1, 8),
                ParamSpec("max_nlps", int, 2, "NLPs solved, for the best-ranked sequences", 1, 50),
                switch_cost,
                knots,
                nlp_solver,
                step,
            ),
            _available_ipopt,
        ),
        SolverSpec(
            "minlp",
            "mode choice as integers over a horizon of slides (CasADi/bonmin), then the trajectory NLP",
            _minlp,
            (
                objective,
                ParamSpec(
                    "horizon", int, 0,
                    "slide slots in the MINLP, a roll may follow each but the last "
                    "(0: what the lattice's best sequence needs, and at least 3 and 2 + the rolls needed)",
                    0, 6,
                ),
                switch_cost,
                ParamSpec("slide_samples", int, 3, "points per slide where the MINLP checks the chain", 2, 10),
                ParamSpec("roll_samples", int, 7, "roll angles where the MINLP checks the four-bar", 2, 31),
                knots,
                nlp_solver,
                step,
            ),
            _available_bonmin,
        ),
    ]
