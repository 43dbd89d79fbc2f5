"""Figures of execution runs: the object's path (the paper's Fig. 5) and a GIF of the camera view.

:func:`plot_runs` draws one panel per run, side by side: the object's true path (and the
measured poses, where the camera saw the marker), the planned path for reference, the
start and the goal, with the run's four metrics in the panel's title. It uses
:class:`matplotlib.figure.Figure` directly (no pyplot, no window). :func:`write_video`
writes the frames a run kept (``RunOptions.video_every_s``) as an animated GIF with
Pillow, in real time, with the detected object marker, the goal pose's marker and the
reference marker outlined and labelled, and the time and the phase on each frame. Both
raise :class:`~vfopt.errors.VfoptError` naming the ``pip install`` to run when the library
is missing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vfopt.errors import VfoptError
from vfopt.execution import RunResult
from vfopt.plots.common import figure_class, save_figure, status_words

if TYPE_CHECKING:
    from vfopt.model import Rectangle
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
        f"{letter}) {label}: {status_words(result.status)}\n"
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
    obj: Rectangle | None = None,
    scale: float = 1.0,
    speed: float = 1.0,
) -> Path:
    """Write the run's kept camera frames as an animated GIF, in real time by default.

    Each frame is shown for the hand time until the next one (divided by ``speed``), at
    the camera's resolution times ``scale`` (640x480 for the default camera). Drawn on
    it: the detected object marker (green outline, when detected), the goal pose's
    marker (red outline), the reference marker on the gripper (blue outline), each
    labelled, and a banner with the hand time and the phase (the
    friction configuration the hand reported then, and whether a finger was moving).
    ``obj`` (the object the camera saw) places the reference marker at the gripper
    plane's depth; without it the object's top face is assumed.
    Raises :class:`VfoptError` when the run kept no frames (run it with
    ``RunOptions(video_every_s=...)``) or Pillow is missing.
    """
    try:
        from PIL import Image, ImageDraw, ImageFont, ImageOps
    except ImportError:
        raise VfoptError("writing a GIF needs Pillow: pip install 'vfopt[plot]'") from None
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout, marker_corners_in_plane
    from vfopt.vision.render import RenderOptions

    if not result.video:
        raise VfoptError("the run kept no camera frames: run it with a video interval (RunOptions.video_every_s)")
    if not (scale > 0 and speed > 0):
        raise ValueError(f"expected scale > 0 and speed > 0, found scale={scale!r}, speed={speed!r}")
    camera = camera or Camera()
    layout = layout or MarkerLayout()

    def pixels(us: Any, vs: Any) -> list[tuple[float, float]]:
        return [(float(u) * scale, float(v) * scale) for u, v in zip(us, vs)]

    goal_px = pixels(*camera.project(*marker_corners_in_plane(result.goal, layout.object_marker_m)))
    depth = None if obj is None else camera.distance_m + RenderOptions().thickness_m(obj)
    reference_px = pixels(*camera.project(*marker_corners_in_plane(layout.reference_pose, layout.reference_marker_m),
                                          depth_m=depth))
    font = _font(ImageFont, round(13 * max(scale, 0.5)))
    times = [frame.t_s for frame in result.video]
    gaps = [b - a for a, b in zip(times, times[1:])]
    last_gap = sorted(gaps)[len(gaps) // 2] if gaps else 0.2
    durations = [max(20, round(1000 * gap / speed)) for gap in [*gaps, last_gap]]
    palette = Image.new("P", (1, 1))  # the 16 grey levels and the overlays' colours, exactly
    palette.putpalette([c for level in range(0, 256, 16) for c in (level, level, level)]
                       + [c for colour in _COLOURS.values() for c in colour] + [255, 255, 255, 0, 0, 0])
    images = []
    for frame in result.video:
        # 16 grey levels: the sensor noise in the low bits would make the GIF five times larger.
        image = ImageOps.posterize(Image.fromarray(frame.image).convert("RGB"), 4)
        if scale != 1.0:
            image = image.resize((round(image.width * scale), round(image.height * scale)))
        draw = ImageDraw.Draw(image)
        _outline(draw, goal_px, _COLOURS["goal"], "goal", font)
        _outline(draw, reference_px, _COLOURS["reference"], "reference marker", font)
        if frame.marker_corners_px is not None:
            corners = [(float(u) * scale, float(v) * scale) for u, v in frame.marker_corners_px]
            _outline(draw, corners, _COLOURS["object"], "object (detected)", font)
            draw.line([corners[0], corners[1]], fill=_COLOURS["object"], width=3)  # the marker's top edge
        banner = f"t = {frame.t_s:5.1f} s   {_phase(result, frame.t_s)}"
        box = draw.textbbox((6, 6), banner, font=font)
        draw.rectangle((box[0] - 3, box[1] - 3, box[2] + 3, box[3] + 3), fill=(0, 0, 0))
        draw.text((6, 6), banner, fill=_COLOURS["text"], font=font)
        images.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(target, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=False)
    return target


_COLOURS = {"goal": (230, 40, 40), "reference": (40, 110, 240), "object": (40, 200, 60), "text": (255, 255, 0)}


def _font(image_font: Any, size: int) -> Any:
    try:
        return image_font.load_default(size=size)  # Pillow >= 10.1: a scalable font
    except TypeError:  # older Pillow: the fixed bitmap font
        return image_font.load_default()


def _outline(draw: Any, corners: list[tuple[float, float]], colour: tuple[int, int, int], label: str,
             font: Any) -> None:
    """A marker's outline with its label just above its highest corner."""
    draw.polygon(corners, outline=colour, width=2)
    x = min(u for u, _ in corners)
    y = min(v for _, v in corners)
    box = draw.textbbox((x, y), label, font=font, anchor="lb")
    draw.rectangle((box[0] - 2, box[1] - 4, box[2] + 2, box[3] - 1), fill=(255, 255, 255))
    draw.text((x, y - 2), label, fill=colour, font=font, anchor="lb")


def _phase(result: RunResult, t_s: float) -> str:
    """What the hand was doing at ``t_s``: the friction it reported, and whether a finger moved."""
    from vfopt.model import Friction

    before = [s for s in result.samples if s.t_s <= t_s + 1e-9]
    if not before:
        return ""
    sample = before[-1]
    pair = (sample.friction_left, sample.friction_right)
    words = f"{{{sample.friction_left.value}, {sample.friction_right.value}}}"
    if not sample.moving:
        return f"still, friction {words}"
    high, low = Friction.HIGH, Friction.LOW
    doing = {(high, low): "slide on right", (low, high): "slide on left", (high, high): "roll"}.get(pair, "moving")
    return f"{doing} {words}"
