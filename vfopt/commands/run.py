"""``vfopt run``: plan (and refine), then execute on a hand backend and print the paper's metrics.

Exit codes (DESIGN.md): 0 the run reached its goal, 1 it did not (any other status, or no
plan), 2 bad input.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from vfopt.commands.common import (
    EXIT_FAILED,
    EXIT_OK,
    PLANNER_ONLY,
    add_problem_and_planner_arguments,
    planning_budget,
    resolve_solver,
    select_problem,
    warn_unused,
    write_json,
)
from vfopt.commands.options import FIGURE_SUFFIXES, GIF_NEEDS, PLOT_NEEDS, Integer, OutputPath, Outputs
from vfopt.commands.refine import REFINE_ONLY, add_refine_arguments
from vfopt.errors import ConfigError, UnknownNameError

if TYPE_CHECKING:
    from vfopt.backend_registry import BackendInputs, BackendSpec
    from vfopt.backends import Hand
    from vfopt.control.ibvs import IbvsParams
    from vfopt.control.registry import ControllerSpec
    from vfopt.execution import RunResult
    from vfopt.planning.base import PlanResult
    from vfopt.plugins import Catalog, Named
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera

    T = TypeVar("T", bound=Named)

SERVOS = ("full", "paper")  # vfopt.control.servo_params.ServoKind, without importing it
FAULT_SETS = ("default", "none", "hardware")  # vfopt.sim.faults.FaultPreset, without importing the simulator
ROLL_RULES = ("extreme", "first-fit", "nearest")  # vfopt.control.ibvs.ROLL_RULES, without importing it
VIDEO_EVERY_S = 0.2
PLOT = OutputPath(FIGURE_SUFFIXES, needs=PLOT_NEEDS, what="figure")
VIDEO = OutputPath((".gif",), needs=GIF_NEEDS, what="GIF")
BACKEND_FLAGS = ("hardware", "camera")
"""Backend options with a flag of their own (``--hardware FILE`` is ``--backend-option hardware=FILE``)."""


def register(commands: argparse._SubParsersAction) -> None:
    run = commands.add_parser("run", help="plan and execute a problem on a hand backend (the simulator by default)",
                              add_help=False, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("-h", "--help", action=_HelpListingPlugins, help="show this help (with every controller "
                     "and backend, the plugins' too) and exit")
    add_problem_and_planner_arguments(run, " for the controllers that need a plan")
    run.add_argument("--controller", default="hybrid",
                     help="feedforward, ibvs, hybrid, replan or a plugin's (listed below); default hybrid")
    run.add_argument(
        "--backend", default="sim",
        help="the hand: sim (the simulator; default), emulated (the hardware drivers over emulated devices "
             "driven by the simulator), hardware (the real hand of --hardware) or a plugin's (listed below)",
    )
    run.add_argument("--hardware", metavar="FILE",
                     help="the hand's configuration (default hardware/vf_hand.toml; for emulated: optional)")
    run.add_argument("--camera", metavar="FILE",
                     help="camera calibration file for --backend hardware (default: the configuration's)")
    run.add_argument(
        "--backend-option", dest="backend_options", action="append", default=[], metavar="KEY=VALUE",
        help="an option of the backend (repeatable; each backend's are listed below)",
    )
    run.add_argument("--seed", type=Integer(0), default=0, help="seed of the simulator's faults and camera (default 0)")
    run.add_argument(
        "--faults", choices=FAULT_SETS, default="default",
        help="the simulator's faults: default (slip, move errors, noise, delays), none, or hardware "
             "(calibrated to the paper's hand: docs/execution.md)",
    )
    run.add_argument(
        "--fault", dest="fault_values", action="append", default=[], metavar="NAME=VALUE",
        help="override one field of the fault set (repeatable, SI units as the name says), e.g. --fault slip_bias=0.2",
    )
    run.add_argument(
        "--roll-at", choices=ROLL_RULES,
        help="where the servo rolls to fix a label error: extreme (the paper's rule, the ibvs default), "
             "first-fit (as soon as a roll fits; the default for hybrid's label errors left after the plan), "
             "nearest",
    )
    run.add_argument(
        "--servo", choices=SERVOS,
        help="the visual servo of ibvs, hybrid and replan: full (vfopt's, the default) or paper (the law, the "
             "slide selection and the paper's orientation rule only: no routes, escapes, learnt jump or slip, "
             "no adaptation, no prediction while the marker is hidden)",
    )
    run.add_argument("--json", action="store_true", help="print the run as JSON (schema vfopt.run/1)")
    run.add_argument("--plot", metavar="FILE.png", type=PLOT, help="write the Fig. 5-style object path to FILE.png")
    run.add_argument("--video", metavar="FILE.gif", type=VIDEO, help="write the camera view as an animated GIF")
    add_refine_arguments(run, flag=True)
    run.set_defaults(handler=execute)


class _HelpListingPlugins(argparse.Action):
    """``-h``: the help with the controllers and backends appended, plugins' included.

    They are listed only when asked for, so that building the parser (every ``vfopt``
    command) discovers no plugin.
    """

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        parser.epilog = listing()
        parser.print_help()
        parser.exit()


def listing() -> str:
    """The controllers and backends ``--controller`` and ``--backend`` take, each with its origin."""
    from vfopt.backend_registry import BACKENDS
    from vfopt.control.registry import CONTROLLERS

    lines = ["controllers (--controller NAME):"]
    for name, entry in CONTROLLERS.entries().items():
        lines.append(f"  {name:<14} {entry.spec.summary}  [{entry.origin}]")
    lines.append("backends (--backend NAME):")
    for name, backend in BACKENDS.entries().items():
        lines.append(f"  {name:<14} {backend.spec.summary}  [{backend.origin}]")
        for key, doc in backend.spec.options.items():
            lines.append(f"  {'':<14}   option {key}: {doc}")
    return "\n".join(lines)


def execute(args: argparse.Namespace) -> int:
    from vfopt.backend_registry import BackendInputs
    from vfopt.planning.validate import endpoint_problem
    from vfopt.sim.faults import fault_preset

    planning_budget(args)  # a bad --time-limit fails before anything runs
    faults = fault_preset(args.faults, args.fault_values)  # bad fault values fail before planning too
    controller = _controller_spec(args.controller)
    backend = _backend_spec(args.backend)
    options = backend_options(args, backend)
    _warn_unused(args, controller)
    refiner = _refiner(args) if args.refine and controller.needs_plan else None  # ibvs plans nothing
    problem = select_problem(args.problem, args.case)
    invalid = endpoint_problem(problem)
    if invalid is not None:  # every controller alike: which end, which limit, by how much
        status, why = invalid
        return _not_run(args, problem, f"{status.value}: {why}", {})
    hand, camera = _hand(backend, BackendInputs(problem, args.seed, args.faults, options, faults))
    try:
        return _plan_and_run(args, problem, controller, refiner, hand, camera)
    finally:
        hand.close()


def _controller_spec(name: str) -> ControllerSpec:
    from vfopt.control.registry import CONTROLLERS

    return _look_up(CONTROLLERS, name, "--controller")


def _backend_spec(name: str) -> BackendSpec:
    from vfopt.backend_registry import BACKENDS

    return _look_up(BACKENDS, name, "--backend")


def _look_up(catalog: Catalog[T], name: str, flag: str) -> T:
    """``catalog``'s spec of ``name``; an unknown name is bad input naming ``flag``."""
    try:
        return catalog.get(name)
    except UnknownNameError as exc:
        raise UnknownNameError(str(exc), source=flag) from None


def backend_options(args: argparse.Namespace, backend: BackendSpec) -> dict[str, str]:
    """``--backend-option KEY=VALUE`` items and the ``--hardware``/``--camera`` flags, each one the backend takes."""
    from vfopt.backend_registry import BACKENDS
    from vfopt.planning.specs import suggest

    options: dict[str, str] = {}
    for flag in BACKEND_FLAGS:
        value = getattr(args, flag)
        if value is None:
            continue
        if flag not in backend.options:
            takers = [spec.name for spec in BACKENDS if flag in spec.options]
            raise ConfigError(f"--{flag} is for --backend {' or '.join(takers)}, found --backend {backend.name}")
        options[flag] = value
    for item in args.backend_options:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"expected KEY=VALUE, found {item!r}", source="--backend-option")
        if key not in backend.options:
            known = ", ".join(backend.options) or "none"
            raise UnknownNameError(f"backend {backend.name!r} has no option {key!r}{suggest(key, backend.options)} "
                                   f"(its options: {known})", source="--backend-option")
        options[key] = value.strip()
    return options


def _hand(backend: BackendSpec, inputs: BackendInputs) -> tuple[Hand, Camera | None]:
    """The backend, opened here so that a missing device fails before planning; and its detector's camera."""
    from vfopt.backend_registry import open_or_explain

    hand = backend.factory(inputs)
    try:
        open_or_explain(hand)
        camera = None if backend.detector_camera is None else backend.detector_camera(inputs)
    except BaseException:
        hand.close()
        raise
    return hand, camera


def _plan_and_run(args: argparse.Namespace, problem: Problem, spec: ControllerSpec, refiner: Any, hand: Hand,
                  camera: Camera | None) -> int:
    from vfopt.control.registry import ControllerInputs
    from vfopt.execution import RunOptions, run

    plan = trajectory = None
    extra: dict[str, Any] = {}
    if spec.needs_plan:
        plan = _plan(args, problem)
        extra["plan"] = _plan_summary(plan)
        if not plan.success:
            return _no_plan(args, problem, plan, extra)
        if refiner is not None:
            from vfopt.commands.refine import make_objective

            refined = refiner.refine(problem, plan, make_objective(args))
            trajectory = refined.trajectory
            extra["refine"] = {"status": refined.status.value, "message": refined.message,
                               "duration_s": trajectory.duration_s}
    servo = _servo_params(args)
    if servo is not None:
        extra["servo"] = {"roll_at": servo.roll_at, "step_rule": servo.step_rule, "servo": servo.servo.value}
    controller = spec.factory(ControllerInputs(problem, plan, trajectory, servo))
    options = RunOptions(video_every_s=VIDEO_EVERY_S if args.video else None)
    result = run(controller, hand, problem, seed=args.seed, options=options, camera=camera)
    outputs = Outputs()
    if args.plot:
        from vfopt.plots.run import plot_runs

        outputs.write("--plot", args.plot, lambda: plot_runs([(controller.name, result)], problem, args.plot,
                                                              plan=plan, trajectory=trajectory))
    if args.video:
        from vfopt.plots.run import write_video

        outputs.write("--video", args.video,
                      lambda: write_video(result, args.video, camera=camera, obj=problem.true_model.obj))
    if args.json:
        from vfopt.run_serialize import run_to_json

        write_json(run_to_json(result, problem.name, extra))
    else:
        print_summary(result, problem, extra, outputs.written)
    outputs.finish()
    return EXIT_OK if result.success else EXIT_FAILED


def _warn_unused(args: argparse.Namespace, kind: Any) -> None:
    """Options that do nothing with this controller say so (on stderr) before the run."""
    if not kind.needs_plan:
        warn_unused(args, (*PLANNER_ONLY, ("refine", "--refine", False), *REFINE_ONLY),
                    f"with --controller {args.controller} (it plans nothing)")
    elif not args.refine:
        warn_unused(args, REFINE_ONLY, "without --refine")
    if args.controller == "feedforward":
        warn_unused(args, (("roll_at", "--roll-at", None),), "with --controller feedforward (it does not servo)")


def _servo_params(args: argparse.Namespace) -> IbvsParams | None:
    """The servo's parameters of ibvs, hybrid and replan, ``--roll-at`` and ``--servo`` applied (None: feedforward)."""
    if args.controller == "feedforward":
        return None
    from dataclasses import replace

    from vfopt.control.hybrid import HYBRID_SERVO
    from vfopt.control.ibvs import IbvsParams
    from vfopt.control.replan import REPLAN_SERVO

    params = {"hybrid": HYBRID_SERVO, "replan": REPLAN_SERVO}.get(args.controller, IbvsParams())
    if args.roll_at is not None:
        params = replace(params, roll_at=args.roll_at)
    return params if args.servo is None else replace(params, servo=args.servo)


def _refiner(args: argparse.Namespace) -> Any:
    try:
        from vfopt.commands.refine import make_refiner
        from vfopt.optimize.refine import available
    except ImportError:
        raise ConfigError("refinement needs the optimize extra: pip install 'vfopt[optimize]'",
                          source="--refine") from None
    why_not = available(args.nlp_solver)
    if why_not is not None:
        raise ConfigError(f"refinement is not available: {why_not}", source="--refine")
    return make_refiner(args)


def _plan(args: argparse.Namespace, problem: Problem) -> PlanResult:
    from vfopt.planning.registry import REGISTRY

    solver, params, source = resolve_solver(args.solver, args.settings)
    planner = REGISTRY.create(solver, source=source, **params)
    return planner.solve(problem, planning_budget(args))


def _plan_summary(plan: PlanResult) -> dict[str, Any]:
    """The run document's ``plan``: the plan's status and metrics (null without a plan, as in vfopt.plan/1)."""
    m = plan.metrics
    measured = bool(plan.waypoints)
    return {"solver": plan.solver, "status": plan.status.value,
            **{name: getattr(m, name) if measured else None
               for name in ("switches", "path_length_m", "actions", "rotations")}}


def _no_plan(args: argparse.Namespace, problem: Problem, plan: PlanResult, extra: dict[str, Any]) -> int:
    return _not_run(args, problem, f"no plan to execute: {plan.status.value}: {plan.message}", extra)


def _not_run(args: argparse.Namespace, problem: Problem, message: str, extra: dict[str, Any]) -> int:
    """A run that never started (no plan, an infeasible start or goal): status not_reached, exit 1.

    Its vfopt.run/1 document has every key a run has; what was never measured is null.
    """
    if args.json:
        from vfopt.run_serialize import not_run_json

        write_json(not_run_json(problem, message, args.controller, args.backend, args.seed, extra))
    else:
        print(f"{problem.name}: not run ({args.controller} on {args.backend})\n  {message}")
    return EXIT_FAILED


def print_summary(result: RunResult, problem: Problem, extra: dict[str, Any], written: list[Path]) -> None:
    """The run in words, with units: the paper's four metrics first (docs/formats.md, "Words and units")."""
    m, s = result.metrics, result.stats
    basis = "true pose" if result.samples and all(x.object_true is not None for x in result.samples) else "measured"
    error = "n/a" if not math.isfinite(m.position_error_m) else f"{m.position_error_m * 100:.3f} cm"
    orientation = "n/a" if not math.isfinite(m.orientation_error_deg) else f"{m.orientation_error_deg:.1f} deg"
    lines = [
        f"{problem.name}: {result.status.value} ({result.controller} on {result.backend}, seed {result.seed})",
        f"  {result.message}",
        f"  accuracy       {error}, {orientation}  ({basis}; tolerance {result.tolerance_m * 100:g} cm)",
        f"  time taken     {m.time_s:.1f} s  (hand time)",
        f"  path length    {m.path_length_m * 100:.1f} cm  (object centre)",
        f"  switches       {m.switches}  (friction changes)",
        f"  loop           {s.steps} steps, {s.frames} frames, {s.detections} detections, "
        f"controller {s.control_mean_s * 1e3:.3f} ms mean / {s.control_max_s * 1e3:.2f} ms max, "
        f"detection {s.detect_mean_s * 1e3:.2f} ms mean",
    ]
    plan = extra.get("plan")
    if plan:
        lines.append(f"  plan           {plan['solver']}: {plan['status']}, {plan['switches']} switches, "
                     f"{plan['path_length_m'] * 100:.1f} cm")
    refine = extra.get("refine")
    if refine:
        lines.append(f"  refined        {refine['status']}: {refine['duration_s']:.2f} s")
    for path in written:
        lines.append(f"  wrote          {path}")
    print("\n".join(lines))
