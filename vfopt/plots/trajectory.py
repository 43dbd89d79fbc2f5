"""Figures of a refined trajectory: finger angles over time, and the object path in the hand.

:func:`plot_angles` draws theta_L and theta_R (deg) over time, the refined trajectory solid
and the time-parametrised lattice plan dashed, on bands coloured by the friction mode in
force (with the joint limits), and below them d_L and d_R. :func:`plot_refined_hand` draws
the hand from above (gripper frame, cm) with the object's centre path before refinement
(the lattice plan) and after (coloured by mode), the object and fingers at the start and
at the end, and their outlines at each roll's start and end and halfway through each slide.

Like :mod:`vfopt.plots.plan`: :class:`matplotlib.figure.Figure` only (no pyplot, no window),
matplotlib imported inside the functions; without it a :class:`~vfopt.errors.VfoptError`
names the ``pip install`` to run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vfopt.model import KinematicModel, Mode
from vfopt.model.contact import object_vertices
from vfopt.plots.common import MODE_COLOURS, MODE_LABELS, figure_class, finger_outline_cm, save_figure, status_words
from vfopt.trajectory import Trajectory, TrajectorySample

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vfopt.optimize.refine import RefineResult
    from vfopt.problem import Problem

__all__ = ["plot_angles", "plot_refined_hand"]

CM = 100.0
BAND_ALPHA = 0.13


def _title(result: RefineResult, problem: Problem) -> str:
    m = result.metrics
    line = (
        f"{problem.name}: refinement {status_words(result.status)} (objective {result.objective_kind.value}); "
        f"{m.duration_s:.2f} s, {m.path_length_m * CM:.2f} cm, {m.switches} switches"
    )
    if result.baseline is not None:
        b = result.baseline
        line += f"\nlattice plan: {b.duration_s:.2f} s, {b.path_length_m * CM:.2f} cm, {b.switches} switches"
    return line


def _mode_bands(ax: Axes, trajectory: Trajectory, labelled: set[Mode]) -> None:
    """Shade each mode's time span; a band runs from a segment's first sample to the next's."""
    segments = list(trajectory.segments())
    starts = [samples[0].t_s for _, samples in segments]
    ends = [*starts[1:], trajectory.samples[-1].t_s]
    for (mode, _), t0, t1 in zip(segments, starts, ends):
        if mode is Mode.NONE or t1 <= t0:
            continue
        label = MODE_LABELS.get(mode) if mode not in labelled else None
        labelled.add(mode)
        ax.axvspan(t0, t1, color=MODE_COLOURS[mode], alpha=BAND_ALPHA, linewidth=0, label=label)


def plot_angles(
    result: RefineResult, problem: Problem, path: str | Path, before: Trajectory | None = None
) -> Path:
    """Write the finger angles (and d) over time of the refined trajectory to ``path``;
    ``before`` (the time-parametrised plan) is drawn dashed."""
    figure_cls = figure_class()
    fig = figure_cls(figsize=(8.6, 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    refined = result.trajectory
    labelled: set[Mode] = set()
    _mode_bands(top, refined, labelled)
    _mode_bands(bottom, refined, set(labelled))
    hand = problem.model.hand
    for theta, colour, limits, name in (
        ("theta_left_rad", "tab:purple", hand.left_range, "theta_L"),
        ("theta_right_rad", "tab:orange", hand.right_range, "theta_R"),
    ):
        times = [s.t_s for s in refined.samples]
        top.plot(times, [math.degrees(getattr(s, theta)) for s in refined.samples], color=colour, linewidth=1.6,
                 marker=".", markersize=3, label=f"{name} refined")
        if before is not None and before is not refined:
            top.plot([s.t_s for s in before.samples], [math.degrees(getattr(s, theta)) for s in before.samples],
                     color=colour, linewidth=1.0, linestyle="--", alpha=0.8, label=f"{name} lattice plan")
        for bound in (limits.min_rad, limits.max_rad):
            top.axhline(math.degrees(bound), color=colour, linewidth=0.7, linestyle=":", alpha=0.9)
    top.set_ylabel("finger angle (deg); dotted: joint limits")
    top.grid(True, linewidth=0.4, alpha=0.5)
    times = [s.t_s for s in refined.samples]
    bottom.plot(times, [s.state.d_left_m * CM for s in refined.samples], color="tab:blue", label="d_L")
    bottom.plot(times, [s.state.d_right_m * CM for s in refined.samples], color="tab:red", label="d_R")
    bottom.set_ylabel("d (cm)")
    bottom.set_xlabel("time (s); shaded: friction mode in force")
    bottom.grid(True, linewidth=0.4, alpha=0.5)
    fig.suptitle(_title(result, problem), fontsize=9)
    fig.legend(loc="outside lower center", ncols=4, fontsize=7.5, frameon=False)
    return save_figure(fig, path)


def plot_refined_hand(
    result: RefineResult, problem: Problem, path: str | Path, before: Trajectory | None = None
) -> Path:
    """Write the object path before (``before``, the time-parametrised plan) and after refinement."""
    figure_cls = figure_class()
    model = problem.model
    fig = figure_cls(figsize=(7.4, 8.4), layout="constrained")
    ax = fig.add_subplot()
    w_p = model.hand.palm_width_m * CM
    ax.plot([0.0, w_p], [0.0, 0.0], color="black", linewidth=4, solid_capstyle="butt", zorder=3, label="palm")
    refined = result.trajectory
    if refined.samples:
        first, last = refined.samples[0], refined.samples[-1]
        _fingers(ax, model, first, "#d9d9d9", "fingers at start")
        _fingers(ax, model, last, "#737373", "fingers at end")
        _fingers_along(ax, model, refined.samples)
    if before is not None and before.samples:
        xs = [s.object.x_m * CM for s in before.samples]
        ys = [s.object.y_m * CM for s in before.samples]
        ax.plot(xs, ys, color="0.35", linewidth=1.2, linestyle="--", zorder=4, label="lattice plan (before)")
    labelled: set[Mode] = set()
    samples = refined.samples
    for a, b in zip(samples, samples[1:]):
        mode = b.mode
        label = f"refined: {MODE_LABELS.get(mode, mode.value)}" if mode not in labelled else None
        labelled.add(mode)
        ax.plot([a.object.x_m * CM, b.object.x_m * CM], [a.object.y_m * CM, b.object.y_m * CM],
                color=MODE_COLOURS[mode], linewidth=2.2, zorder=5, label=label)
    if samples:
        ax.plot([s.object.x_m * CM for s in samples], [s.object.y_m * CM for s in samples], linestyle="none",
                marker="o", markersize=2.2, color="black", zorder=6, label="knots")
        _object(ax, model, samples[0], "#ffd92f", "object at start")
        _object(ax, model, samples[-1], "#fc8d62", "object at end")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.set_xlabel("x (cm): gripper frame, from the left pivot toward the right pivot")
    ax.set_ylabel("y (cm): away from the palm")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    fig.suptitle(_title(result, problem), fontsize=9)
    fig.legend(loc="outside lower center", ncols=2, fontsize=7.5, frameon=False)
    return save_figure(fig, path)


def _fingers(ax: Axes, model: KinematicModel, s: TrajectorySample, colour: str, label: str) -> None:
    from matplotlib.patches import Polygon

    for left, theta in ((True, s.theta_left_rad), (False, s.theta_right_rad)):
        ax.add_patch(Polygon(finger_outline_cm(model.hand, theta, left), closed=True, facecolor=colour,
                             edgecolor="black", linewidth=0.6, alpha=0.7, zorder=2, label=label if left else None))


def _fingers_along(ax: Axes, model: KinematicModel, samples: Sequence[TrajectorySample]) -> None:
    """Finger outlines (and the object's) where the reader checks contact: at each roll's start
    and end, and halfway through each slide, in the mode's colour."""
    from matplotlib.patches import Polygon

    segments: list[tuple[Mode, list[TrajectorySample]]] = []  # (mode, its samples, from the one before it)
    for a, b in zip(samples, samples[1:]):
        if segments and segments[-1][0] is b.mode:
            segments[-1][1].append(b)
        else:
            segments.append((b.mode, [a, b]))
    labelled: set[str] = set()
    for mode, segment in segments:
        is_roll = mode is Mode.ROTATE
        shown = [segment[0], segment[-1]] if is_roll else [segment[len(segment) // 2]]
        kind = "roll" if is_roll else "slide"
        for s in shown:
            label = None if kind in labelled else (
                "fingers and object at a roll's start and end" if is_roll
                else "fingers and object halfway through a slide")
            labelled.add(kind)
            for left, theta in ((True, s.theta_left_rad), (False, s.theta_right_rad)):
                ax.add_patch(Polygon(finger_outline_cm(model.hand, theta, left), closed=True, facecolor="none",
                                     edgecolor=MODE_COLOURS[mode], linewidth=0.8, linestyle="-" if is_roll else ":",
                                     zorder=3, label=label if left else None))
            vx, vy = object_vertices(model.obj, s.object.x_m, s.object.y_m, s.object.yaw_rad)
            ax.add_patch(Polygon(np.column_stack([vx, vy]) * CM, closed=True, facecolor="none",
                                 edgecolor=MODE_COLOURS[mode], linewidth=0.9, linestyle="-" if is_roll else ":",
                                 zorder=4))


def _object(ax: Axes, model: KinematicModel, s: TrajectorySample, face: str, label: str) -> None:
    from matplotlib.patches import Polygon

    vx, vy = object_vertices(model.obj, s.object.x_m, s.object.y_m, s.object.yaw_rad)
    corners: Any = np.column_stack([vx, vy]) * CM
    ax.add_patch(Polygon(corners, closed=True, facecolor=face, edgecolor="black", linewidth=1.4, alpha=0.55,
                         zorder=3, label=label))
