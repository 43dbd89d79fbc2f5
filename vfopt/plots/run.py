"""Figures of execution runs: the object's path (the paper's Fig. 5) and a GIF of the camera view.

:func:`plot_runs` draws one panel per run, side by side: the object's true path (and the
measured poses, where the camera saw the marker), the planned path for reference, the
start and the goal, with the run's four metrics in the panel's title. It uses
:class:`matplotlib.figure.Figure` directly (no pyplot, no window). :func:`write_video`
writes the frames a run kept (``RunOptions.video_every_s``) as an animated GIF with
Pillow (which matplotlib brings), the detected object marker outlined in green and the
goal pose's marker in red. Both raise :class:`~vfopt.errors.VfoptError` naming the
``pip install`` to run when the library is missing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vfopt.errors import VfoptError
from vfopt.execution import RunResult
from vfopt.plots.common import figure_class, save_figure

if TYPE_CHECKING:
    from vfopt.planning.base import PlanResult
    from vfopt.problem import Problem
    from vfopt.trajectory import Trajectory
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout

__all__ = ["plot_runs", "write_video"]

CM = 100.0
PANEL_LETTERS = "abcdefghij"


def plot_runs(
    runs: Sequence[tuple[str, RunResult]],
    problem: Problem,
    path: str | Path,
    *,
    plan: PlanResult | None = None,
    trajectory: Trajectory | None = None,
    title: str | None = None,
) -> Path:
    """Write a Fig. 5-style figure of ``runs`` ((label, result) pairs) to ``path``.

    ``plan`` (or a ``trajectory``) adds the planned object path, dashed, to every panel.
    """
    if not runs:
        raise ValueError("expected at least one run to plot, found none")
    planned = _planned_path(plan, trajectory)
    fig = figure_class()(figsize=(4.2 * len(runs), 4.6), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    for i, (ax, (label, result)) in enumerate(zip(axes, runs)):
        _panel(ax, label, result, planned, PANEL_LETTERS[i % len(PANEL_LETTERS)])
    fig.suptitle(title or f"{problem.name}: object path in the gripper frame (cm)")
    return save_figure(fig, path, dpi=110)


def _planned_path(plan: PlanResult | None, trajectory: Trajectory | None) -> np.ndarray | None:
    if trajectory is not None and trajectory.samples:
        return np.array([(s.object.x_m, s.object.y_m) for s in trajectory.samples])
    if plan is not None and plan.waypoints:
        return np.array([(w.configuration.object.x_m, w.configuration.object.y_m) for w in plan.waypoints])
    return None


def _panel(ax: Any, label: str, result: RunResult, planned: np.ndarray | None, letter: str) -> None:
    true = np.array([(s.object_true.x_m, s.object_true.y_m) for s in result.samples if s.object_true is not None])
    measured = np.array(
        [(s.object_measured.x_m, s.object_measured.y_m) for s in result.samples if s.object_measured is not None]
    )
    if planned is not None:
        ax.plot(planned[:, 0] * CM, planned[:, 1] * CM, "--", color="0.6", lw=1.2, label="plan (believed model)")
    if len(true):
        ax.plot(true[:, 0] * CM, true[:, 1] * CM, "-", color="tab:blue", lw=1.6, label="object (true)")
        ax.plot(true[0, 0] * CM, true[0, 1] * CM, "o", color="#ffd92f", mec="black", ms=9, label="start")
    if len(measured):
        ax.plot(measured[:, 0] * CM, measured[:, 1] * CM, ".", color="tab:orange", ms=3, label="measured")
    goal = result.goal
    ax.plot(goal.x_m * CM, goal.y_m * CM, "*", color="#fc8d62", mec="black", ms=15, label="goal")
    m = result.metrics
    error = "n/a" if not math.isfinite(m.position_error_m) else f"{m.position_error_m * CM:.2f} cm"
    ax.set_title(
        f"{letter}) {label}: {result.status.value}\n"
        f"error {error}, {m.time_s:.1f} s, path {m.path_length_m * CM:.1f} cm, {m.switches} switches",
        fontsize=9,
    )
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")


def write_video(
    result: RunResult,
    path: str | Path,
    *,
    camera: Camera | None = None,
    layout: MarkerLayout | None = None,
    scale: float = 0.5,
    frame_ms: int = 100,
) -> Path:
    """Write the run's kept camera frames as an animated GIF.

    Each frame shows the detected object marker (green outline, when detected), the
    goal pose's marker (red outline) and the time. ``scale`` shrinks the frames.
    Raises :class:`VfoptError` when the run kept no frames (run it with
    ``RunOptions(video_every_s=...)``) or Pillow is missing.
    """
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        raise VfoptError("writing a GIF needs Pillow: pip install 'vfopt[plot]' (matplotlib brings it)") from None
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout, marker_corners_in_plane

    if not result.video:
        raise VfoptError("the run kept no camera frames: run it with a video interval (RunOptions.video_every_s)")
    camera = camera or Camera()
    layout = layout or MarkerLayout()
    gu, gv = camera.project(*marker_corners_in_plane(result.goal, layout.object_marker_m))
    goal_px = [(float(u) * scale, float(v) * scale) for u, v in zip(gu, gv)]
    images = []
    for frame in result.video:
        image = Image.fromarray(frame.image).convert("RGB")
        if scale != 1.0:
            image = image.resize((round(image.width * scale), round(image.height * scale)))
        draw = ImageDraw.Draw(image)
        draw.polygon(goal_px, outline=(230, 40, 40))
        if frame.marker_corners_px is not None:
            corners = [(float(u) * scale, float(v) * scale) for u, v in frame.marker_corners_px]
            draw.polygon(corners, outline=(40, 220, 60))
            draw.line([corners[0], corners[1]], fill=(40, 220, 60), width=2)  # the marker's top edge
        draw.text((4, 4), f"t = {frame.t_s:5.1f} s", fill=(255, 255, 0))
        images.append(image.convert("P", palette=Image.Palette.ADAPTIVE, colors=64))
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(target, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=False)
    return target
