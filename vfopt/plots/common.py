"""What every vfopt figure shares: matplotlib loaded lazily, saving, the mode colours, a finger's outline.

Figures use :class:`matplotlib.figure.Figure` directly, never pyplot, so no window opens
and nothing global is left behind; matplotlib is imported only when a figure is made.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vfopt.errors import VfoptError
from vfopt.model import HandGeometry, Mode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CM = 100.0
"""Metres to centimetres, for the axes."""

MODE_COLOURS = {
    Mode.SLIDE_LEFT: "tab:blue",
    Mode.SLIDE_RIGHT: "tab:red",
    Mode.ROTATE: "tab:green",
    Mode.NONE: "black",
}
MODE_LABELS = {
    Mode.SLIDE_LEFT: "slide on left {low, high}",
    Mode.SLIDE_RIGHT: "slide on right {high, low}",
    Mode.ROTATE: "roll {high, high}",
}


def status_words(status: object) -> str:
    """A status code as a reader reads it: ``not_reached`` -> ``not reached`` (enums by value)."""
    return str(getattr(status, "value", status)).replace("_", " ").lower()


def figure_class() -> type[Figure]:
    """matplotlib's Figure, or a VfoptError naming the extra to install."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - exercised only without matplotlib
        raise VfoptError("plots need matplotlib, which is not installed: pip install 'vfopt[plot]'") from exc
    return Figure


def save_figure(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` to ``path`` (parent folders created) and release it; the path written."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.savefig(target, dpi=dpi)
    finally:
        fig.clear()
    return target


def finger_outline_cm(hand: HandGeometry, theta: float, left: bool) -> np.ndarray:
    """Corners (cm) of a finger at angle ``theta``: from the pivot line to the pad, along u(theta)."""
    length = hand.travel_max_m
    u = np.array([math.cos(theta), math.sin(theta)])
    n = np.array([math.sin(theta), -math.cos(theta)])
    pivot = np.array([0.0, 0.0]) if left else np.array([hand.palm_width_m, 0.0])
    offset = hand.finger_width_m * (n if left else -n)
    corners = [pivot, pivot + length * u, pivot + length * u + offset, pivot + offset]
    return np.asarray(corners) * CM
