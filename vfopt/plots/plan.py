"""Figures of a plan: the finger space (the paper's Fig. 4) and the hand seen from above.

Both functions draw with :class:`matplotlib.figure.Figure` and write the file with
``Figure.savefig``: no pyplot, so no GUI window is ever opened and no global figure
state is touched. matplotlib is imported inside the functions (it is the optional
``plot`` extra); a missing matplotlib raises :class:`~vfopt.errors.VfoptError` naming
the ``pip install`` to run.

Units: metres and radians in the model, cm (and degrees in labels) on the figures.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vfopt.model import Action, Configuration, FingerState, KinematicModel, Mode
from vfopt.model.contact import object_vertices
from vfopt.model.roll import roll_feasible
from vfopt.model.state import alpha_deg
from vfopt.planning.base import PlanResult, Waypoint
from vfopt.plots.common import (
    CM,
    MODE_COLOURS,
    MODE_LABELS,
    figure_class,
    finger_outline_cm,
    save_figure,
    status_words,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vfopt.problem import Problem

__all__ = ["plot_finger_space", "plot_hand"]

ROLL_SHADES = {True: "#8fd18f", False: "#c9a0dc"}  # ccw, cw
EXPANDED_GREYS = ("#707070", "#9a9a9a", "#b8b8b8", "#d0d0d0")  # by k = 0..3
START_COLOUR, GOAL_COLOUR = "#ffd92f", "#fc8d62"
START_STYLE: dict[str, Any] = {
    "marker": "o",
    "color": START_COLOUR,
    "markersize": 10,
    "markeredgecolor": "black",
}
GOAL_STYLE: dict[str, Any] = {
    "marker": "*",
    "color": GOAL_COLOUR,
    "markersize": 17,
    "markeredgecolor": "black",
}
FINGER_START, FINGER_END = "#d9d9d9", "#737373"


# ---------------------------------------------------------------------------------------
# Finger space
# ---------------------------------------------------------------------------------------
def plot_finger_space(result: PlanResult, problem: Problem, path: str | Path) -> Path:
    """Write a Fig. 4-style figure of ``result`` in finger space (d_L, d_R) to ``path``.

    Drawn: the region where a roll can start for the start's orientation (light green
    for CCW, light purple for CW; :func:`vfopt.model.roll.roll_feasible` on the 1 mm
    grid), the states infeasible in both sliding modes (light grey), the expanded nodes
    (grey dots, darker for k = 0 and lighter for k = 1, 2, 3), the path coloured by
    sliding mode, each roll as an arrow from its start to its end state labelled ccw/cw,
    the start and the goal. The title has the solver, epsilon, beta, heuristic, cost,
    switches and expansions; for a result without a plan it has the status and message.

    Parameters
    ----------
    result
        A planner's result; may have no waypoints (infeasible or invalid problems).
    problem
        The problem it solves; its ``model`` gives the limits and the roll region.
    path
        Output file (PNG or any format matplotlib infers from the suffix); parent
        directories are created.

    Returns
    -------
    Path
        The file written.
    """
    figure_cls = figure_class()
    model = problem.model
    hand = model.hand
    title = _title(result, problem)
    fig = figure_cls(figsize=(7.2, 7.2 + 0.17 * title.count("\n")), layout="constrained")
    ax = fig.add_subplot()
    handles: list[Any] = []

    handles += _shade_workspace(ax, model, problem.start.quarter_turns)
    from matplotlib.patches import Rectangle as RectanglePatch

    low, high = hand.travel_min_m * CM, hand.travel_max_m * CM
    travel = RectanglePatch(
        (low, low),
        high - low,
        high - low,
        facecolor="none",
        edgecolor="black",
        linestyle=":",
        linewidth=1.0,
        zorder=1,
        label="finger travel",
    )
    ax.add_patch(travel)
    handles.append(travel)

    expanded = np.asarray(result.expanded, dtype=float).reshape(-1, 3)
    if len(expanded):
        ks = np.round(expanded[:, 2]).astype(int) % 4
        for k in range(4):
            sel = ks == k
            if not sel.any():
                continue
            (line,) = ax.plot(
                expanded[sel, 0] * CM,
                expanded[sel, 1] * CM,
                linestyle="none",
                marker=".",
                markersize=2.5,
                color=EXPANDED_GREYS[k],
                label=f"expanded, alpha = {alpha_deg(k):g} ({sel.sum()})",
                zorder=2,
            )
            handles.append(line)

    goal_cm = (problem.goal.d_left_m * CM, problem.goal.d_right_m * CM)
    handles += _draw_finger_path(ax, result.waypoints, goal_cm)

    for state, style, label in ((problem.start, START_STYLE, "start"), (problem.goal, GOAL_STYLE, "goal")):
        (marker,) = ax.plot(
            state.d_left_m * CM,
            state.d_right_m * CM,
            linestyle="none",
            zorder=6,
            label=f"{label} ({state.d_left_m * CM:.1f}, {state.d_right_m * CM:.1f}, {state.alpha_deg:g})",
            **style,
        )
        handles.append(marker)

    xs = [low, high, problem.start.d_left_m * CM, problem.goal.d_left_m * CM]
    ys = [low, high, problem.start.d_right_m * CM, problem.goal.d_right_m * CM]
    # Equal spans on both axes: the box is square, which constrained layout fits reliably.
    span = 1.08 * max(_finite_max(xs) - _finite_min(xs), _finite_max(ys) - _finite_min(ys))
    for set_lim, values in ((ax.set_xlim, xs), (ax.set_ylim, ys)):
        centre = (_finite_min(values) + _finite_max(values)) / 2.0
        set_lim(centre - span / 2.0, centre + span / 2.0)
    ax.set_aspect("equal")
    ax.set_xlabel("d_L: along the left finger to the object's far edge (cm)")
    ax.set_ylabel("d_R: along the right finger to the object's far edge (cm)")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    fig.suptitle(title, fontsize=9.5)
    # Below the axes, not over them: inside, it hid the top-left band and the nodes expanded there.
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7.5, frameon=False)
    return save_figure(fig, path)


def _shade_workspace(ax: Axes, model: KinematicModel, quarter_turns: int) -> list[Any]:
    """Shade where a roll may start and where no sliding mode closes, for label k."""
    from matplotlib.patches import Patch

    hand = model.hand
    grid = np.arange(hand.travel_min_m, hand.travel_max_m + 5e-4, 0.001)
    dl, dr = np.meshgrid(grid, grid, indexing="ij")
    handles: list[Any] = []
    from vfopt.model import kinematics

    slide_any = np.zeros(dl.shape, dtype=bool)
    for mode in (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT):
        sol = kinematics.chain(hand, model.obj, mode, dl, dr, quarter_turns)
        slide_any |= kinematics.feasible(hand, sol, dl, dr)
    if (~slide_any).any():
        ax.contourf(dl * CM, dr * CM, (~slide_any).astype(float), levels=[0.5, 1.5], colors=["#dddddd"], zorder=0)
        handles.append(Patch(facecolor="#dddddd", label="no sliding mode closes"))
    label = alpha_deg(quarter_turns)
    for ccw in (True, False):
        ok = roll_feasible(hand, model.obj, ccw, dl, dr, quarter_turns)
        if not ok.any():
            continue
        colour = ROLL_SHADES[ccw]
        ax.contourf(dl * CM, dr * CM, ok.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.45, zorder=1)
        direction = "ccw +90" if ccw else "cw -90"
        handles.append(Patch(facecolor=colour, alpha=0.45, label=f"roll {direction} can start (alpha = {label:g})"))
    return handles


def _label_offset(
    a: tuple[float, float], b: tuple[float, float], goal: tuple[float, float]
) -> tuple[tuple[float, float], tuple[float, float], str, str]:
    """Anchor (data), offset (points) and alignment of a roll's label.

    Beside the arrow a-b, 40 % of the way along it, on the side of the goal (the path
    that follows the roll usually runs on the other side), unless that puts it on the goal.
    """
    dx, dy = b[0] - a[0], b[1] - a[1]
    norm = math.hypot(dx, dy) or 1.0
    px, py = -dy / norm, dx / norm
    anchor = (a[0] + 0.4 * dx, a[1] + 0.4 * dy)
    toward = px * (goal[0] - anchor[0]) + py * (goal[1] - anchor[1])
    if toward < 0 or math.hypot(goal[0] - anchor[0], goal[1] - anchor[1]) < 1.5:
        px, py = -px, -py
    ha = "left" if px > 0.3 else "right" if px < -0.3 else "center"
    va = "bottom" if py > 0.3 else "top" if py < -0.3 else "center"
    return anchor, (10 * px, 10 * py), ha, va


def _draw_finger_path(ax: Axes, waypoints: Sequence[Waypoint], goal: tuple[float, float]) -> list[Any]:
    """The path in (d_L, d_R), slides coloured by mode, rolls as labelled arrows."""
    if not waypoints:
        return []
    handles: dict[Mode, Any] = {}
    run: list[tuple[float, float]] = []
    run_mode: Mode | None = None

    def flush() -> None:
        if run_mode is not None and len(run) > 1:
            xs, ys = zip(*run, strict=True)
            (line,) = ax.plot(
                xs,
                ys,
                color=MODE_COLOURS[run_mode],
                linewidth=2.2,
                solid_capstyle="round",
                zorder=4,
                label=MODE_LABELS[run_mode],
            )
            handles.setdefault(run_mode, line)

    previous = waypoints[0].configuration.state
    for waypoint in waypoints[1:]:
        state = waypoint.configuration.state
        a = (previous.d_left_m * CM, previous.d_right_m * CM)
        b = (state.d_left_m * CM, state.d_right_m * CM)
        action = waypoint.action
        if action is not None and action.is_rotation:
            flush()
            run, run_mode = [], None
            ccw = action is Action.ROTATE_CCW
            ax.annotate(
                "",
                xy=b,
                xytext=a,
                zorder=5,
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": MODE_COLOURS[Mode.ROTATE],
                    "lw": 2.0,
                    "linestyle": "--",
                    "shrinkA": 0,
                    "shrinkB": 0,
                    "mutation_scale": 16,
                },
            )
            ax.plot(
                *a,
                marker="D",
                color=MODE_COLOURS[Mode.ROTATE],
                markersize=6,
                markeredgecolor="black",
                zorder=6,
            )
            anchor, offset, ha, va = _label_offset(a, b, goal)
            ax.annotate(
                f"{'ccw +90' if ccw else 'cw -90'}\n({a[0]:.1f}, {a[1]:.1f}) to ({b[0]:.1f}, {b[1]:.1f})",
                xy=anchor,
                xytext=offset,
                textcoords="offset points",
                fontsize=8,
                zorder=7,
                ha=ha,
                va=va,
                color="darkgreen",
                bbox={
                    "boxstyle": "round,pad=0.2",
                    "facecolor": "white",
                    "alpha": 0.8,
                    "edgecolor": "darkgreen",
                },
            )
            if Mode.ROTATE not in handles:
                from matplotlib.lines import Line2D

                handles[Mode.ROTATE] = Line2D(
                    [],
                    [],
                    color=MODE_COLOURS[Mode.ROTATE],
                    linestyle="--",
                    marker="D",
                    markersize=5,
                    markeredgecolor="black",
                    label="roll: start (diamond) to end state",
                )
        else:
            mode = waypoint.mode
            if mode is not run_mode:
                flush()
                run, run_mode = [a], mode
            run.append(b)
        previous = state
    flush()
    order = (Mode.SLIDE_LEFT, Mode.SLIDE_RIGHT, Mode.ROTATE)
    return [handles[m] for m in order if m in handles]


def _cost_words(result: PlanResult) -> str:
    """The cost as the summary words it: a lattice cost in cm, or the NLP planners' objective (no unit)."""
    if "objective" in result.params:
        return f"objective {result.cost:.4g}"
    return f"lattice cost {result.cost * CM:.1f} cm"


def _title(result: PlanResult, problem: Problem) -> str:
    params = result.params
    parts = [f"{result.solver}"]
    for key, symbol in (("epsilon", "eps"), ("beta", "beta")):
        value = params.get(key)
        if isinstance(value, int | float):
            parts.append(f"{symbol} = {value:g}")
    if "heuristic" in params:
        parts.append(f"h = {params['heuristic']}")
    first = f"{problem.name}: " + ", ".join(parts)
    stats = f"expansions {result.stats.expansions}, {result.stats.time_s * 1e3:.0f} ms"
    if result.success:
        m = result.metrics
        second = (
            f"{_cost_words(result)}, switches {m.switches}, actions {m.actions} "
            f"({m.rotations} roll{'s' if m.rotations != 1 else ''}), {stats}"
        )
        if result.status.value != "exact":
            second = f"{status_words(result.status)}: " + second
        return first + "\n" + second
    message = textwrap.shorten(result.message, 150, placeholder=" ...")
    return first + f"\n{status_words(result.status)}, {stats}\n" + "\n".join(textwrap.wrap(message, 80))


# ---------------------------------------------------------------------------------------
# The hand
# ---------------------------------------------------------------------------------------
def plot_hand(result: PlanResult, problem: Problem, path: str | Path, every: int | None = None) -> Path:
    """Write the object's path inside the hand (gripper frame, cm) to ``path``.

    Drawn: the palm between the pivots O = (0, 0) and P = (w_p, 0); each finger as a
    thin rectangle from its pivot line (along u(theta) = (cos, sin), length travel_max)
    to its pad, offset by f_w along +n(theta_L) = (sin, -cos) for the left finger and
    -n(theta_R) for the right one, at the start (light) and at the end (dark), outlined
    at each roll's start and end (the roll's colour) and at the intermediate waypoints
    drawn (dotted); the object at the start, the goal, every roll (mid-roll dashed, with
    the fingers' pads dashed) and at intermediate waypoints (faded); and the centre's
    path, coloured by mode (rolls sampled along their four-bar).

    Parameters
    ----------
    result, problem, path
        As for :func:`plot_finger_space`.
    every
        Draw the object at every ``every``-th waypoint; None picks about six.

    Returns
    -------
    Path
        The file written.
    """
    if every is not None and every <= 0:
        raise ValueError(f"expected every > 0 (or None), found {every!r}")
    figure_cls = figure_class()
    model = problem.model
    hand = model.hand
    fig = figure_cls(figsize=(7.4, 8.6), layout="constrained")
    ax = fig.add_subplot()
    w_p = hand.palm_width_m * CM

    ax.plot([0.0, w_p], [0.0, 0.0], color="black", linewidth=4, solid_capstyle="butt", zorder=3, label="palm")
    ax.plot(
        [0.0, w_p],
        [0.0, 0.0],
        linestyle="none",
        marker="o",
        color="white",
        markeredgecolor="black",
        markersize=7,
        zorder=4,
    )
    ax.annotate("O", (0.0, 0.0), xytext=(-6, -14), textcoords="offset points", fontsize=9)
    ax.annotate("P", (w_p, 0.0), xytext=(-2, -14), textcoords="offset points", fontsize=9)

    waypoints = result.waypoints
    if waypoints:
        start_config: Configuration | None = waypoints[0].configuration
        end_config: Configuration | None = waypoints[-1].configuration
        goal_config = None
    else:
        start_config = _any_configuration(model, problem.start)
        end_config = None
        goal_config = _any_configuration(model, problem.goal)

    if start_config is not None:
        _draw_fingers(ax, model, start_config, colour=FINGER_START, alpha=0.8, label="fingers at start")
    if end_config is not None:
        _draw_fingers(ax, model, end_config, colour=FINGER_END, alpha=0.65, label="fingers at end")

    if waypoints:
        _draw_hand_path(ax, model, waypoints, every)
    if start_config is not None:
        _draw_object(
            ax,
            model,
            start_config,
            edge="black",
            face=START_COLOUR,
            alpha=0.75,
            label="object at start",
            zorder=6,
            lw=1.6,
        )
    if end_config is not None:
        _draw_object(
            ax,
            model,
            end_config,
            edge="black",
            face=GOAL_COLOUR,
            alpha=0.75,
            label="object at end",
            zorder=6,
            lw=1.6,
        )
    elif goal_config is not None:
        _draw_object(
            ax,
            model,
            goal_config,
            edge="black",
            face=GOAL_COLOUR,
            alpha=0.5,
            label="object at goal (not reached; fingers not drawn)",
            zorder=6,
            lw=1.6,
            linestyle=":",
        )
    if start_config is None and end_config is None and goal_config is None:
        ax.text(
            0.5,
            0.5,
            "neither start nor goal closes in a sliding mode",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=10,
            color="darkred",
        )

    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.set_xlabel("x (cm): gripper frame, from the left pivot O toward the right pivot P")
    ax.set_ylabel("y (cm): away from the palm")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    fig.suptitle(_title(result, problem), fontsize=9.5)
    fig.legend(loc="outside lower center", ncols=3, fontsize=7.5, frameon=False)
    return save_figure(fig, path)


def _draw_hand_path(ax: Axes, model: KinematicModel, waypoints: Sequence[Waypoint], every: int | None) -> None:
    slides = [i for i, w in enumerate(waypoints[1:-1], start=1) if w.action is not None and not w.action.is_rotation]
    if every is None:
        every = max(1, math.ceil(len(slides) / 5)) if slides else 1
    shown = set(slides[every - 1 :: every]) if slides else set()

    labelled: set[str] = set()
    previous = waypoints[0].configuration
    for i, waypoint in enumerate(waypoints[1:], start=1):
        config = waypoint.configuration
        action = waypoint.action
        if action is not None and action.is_rotation:
            ccw = action is Action.ROTATE_CCW
            roll = model.roll_path(previous.state, ccw=ccw)
            xs = [previous.object.x_m * CM] + [c.object.x_m * CM for c in roll]
            ys = [previous.object.y_m * CM] + [c.object.y_m * CM for c in roll]
            colour = MODE_COLOURS[Mode.ROTATE]
            ax.plot(
                xs,
                ys,
                color=colour,
                linewidth=2.0,
                zorder=5,
                label=None if "roll" in labelled else "centre path, roll",
            )
            mid = roll[len(roll) // 2]
            _draw_finger_outlines(ax, model, previous, colour=colour, linestyle="-",
                                  label=None if "roll" in labelled else "fingers at a roll's start and end")
            _draw_finger_outlines(ax, model, config, colour=colour, linestyle="-")
            _draw_pads(ax, model, mid, colour=colour)
            _draw_object(
                ax,
                model,
                mid,
                edge=colour,
                face="none",
                alpha=1.0,
                zorder=5,
                lw=1.2,
                linestyle="--",
                label=None if "roll" in labelled else "object mid-roll (pads dashed)",
            )
            _draw_object(
                ax,
                model,
                config,
                edge=colour,
                face=colour,
                alpha=0.25,
                zorder=5,
                lw=1.4,
                label=None if "roll" in labelled else "object after a roll",
            )
            cx, cy = mid.object.x_m * CM, mid.object.y_m * CM
            ax.annotate(
                "ccw +90" if ccw else "cw -90",
                (cx, cy),
                xytext=(-8, -10),
                textcoords="offset points",
                fontsize=8,
                color="darkgreen",
                zorder=8,
                ha="right",
                va="top",
                bbox={
                    "boxstyle": "round,pad=0.2",
                    "facecolor": "white",
                    "alpha": 0.8,
                    "edgecolor": "darkgreen",
                },
            )
            labelled.add("roll")
        else:
            mode = waypoint.mode
            key = mode.value
            ax.plot(
                [previous.object.x_m * CM, config.object.x_m * CM],
                [previous.object.y_m * CM, config.object.y_m * CM],
                color=MODE_COLOURS.get(mode, "black"),
                linewidth=1.8,
                zorder=5,
                label=None if key in labelled else f"centre path, {MODE_LABELS.get(mode, key)}",
            )
            labelled.add(key)
            if i in shown:
                _draw_finger_outlines(ax, model, config, colour="#777777", linestyle=":",
                                      label=None if "faded" in labelled else "fingers at those waypoints (dotted)")
                _draw_object(
                    ax,
                    model,
                    config,
                    edge="#555555",
                    face="#aaaaaa",
                    alpha=0.15,
                    zorder=4,
                    lw=0.8,
                    label=None if "faded" in labelled else "object at intermediate waypoints",
                )
                labelled.add("faded")
        previous = config


def _finger_outline(model: KinematicModel, theta: float, left: bool) -> np.ndarray:
    """Corners (cm) of a finger: from the pivot line to the pad, along u(theta)."""
    return finger_outline_cm(model.hand, theta, left)


def _draw_fingers(
    ax: Axes, model: KinematicModel, config: Configuration, colour: str, alpha: float, label: str
) -> None:
    from matplotlib.patches import Polygon

    for left, theta in ((True, config.theta_left_rad), (False, config.theta_right_rad)):
        outline = _finger_outline(model, theta, left)
        ax.add_patch(
            Polygon(
                outline,
                closed=True,
                facecolor=colour,
                edgecolor="black",
                linewidth=0.6,
                alpha=alpha,
                zorder=2,
                label=label if left else None,
            )
        )
        # The pad (the contact surface) as a thicker edge.
        ax.plot(outline[2:4, 0], outline[2:4, 1], color="black", linewidth=1.4, zorder=2)


def _draw_finger_outlines(ax: Axes, model: KinematicModel, config: Configuration, colour: str, linestyle: str,
                          label: str | None = None) -> None:
    """Both fingers at ``config`` as unfilled outlines (intermediate states: the object can be checked against them)."""
    from matplotlib.patches import Polygon

    for left, theta in ((True, config.theta_left_rad), (False, config.theta_right_rad)):
        ax.add_patch(Polygon(_finger_outline(model, theta, left), closed=True, facecolor="none", edgecolor=colour,
                             linewidth=0.8, linestyle=linestyle, zorder=3, label=label if left else None))


def _draw_pads(ax: Axes, model: KinematicModel, config: Configuration, colour: str) -> None:
    for left, theta in ((True, config.theta_left_rad), (False, config.theta_right_rad)):
        outline = _finger_outline(model, theta, left)
        ax.plot(outline[2:4, 0], outline[2:4, 1], color=colour, linewidth=1.0, linestyle="--", zorder=3)


def _draw_object(
    ax: Axes,
    model: KinematicModel,
    config: Configuration,
    edge: str,
    face: str,
    alpha: float,
    zorder: int,
    lw: float,
    label: str | None = None,
    linestyle: str = "-",
) -> None:
    """The object's outline at ``config`` (face translucent by ``alpha``, edge opaque)."""
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon

    pose = config.object
    vx, vy = object_vertices(model.obj, pose.x_m, pose.y_m, pose.yaw_rad)
    corners = np.column_stack([vx, vy]) * CM
    facecolor = "none" if face == "none" else to_rgba(face, alpha)
    ax.add_patch(
        Polygon(
            corners,
            closed=True,
            facecolor=facecolor,
            edgecolor=edge,
            linewidth=lw,
            linestyle=linestyle,
            zorder=zorder,
            label=label,
        )
    )
    ax.plot(pose.x_m * CM, pose.y_m * CM, marker="+", color=edge, markersize=6, zorder=zorder)


def _any_configuration(model: KinematicModel, state: FingerState) -> Configuration | None:
    """The state in its first feasible sliding mode, or None if it has none."""
    try:
        modes = model.feasible_modes(state)
    except (ValueError, ArithmeticError):
        return None
    return model.configuration(state, modes[0]) if modes else None


# ---------------------------------------------------------------------------------------
# Shared
# ---------------------------------------------------------------------------------------
def _finite_min(values: Sequence[float]) -> float:
    return min(v for v in values if math.isfinite(v))


def _finite_max(values: Sequence[float]) -> float:
    return max(v for v in values if math.isfinite(v))
