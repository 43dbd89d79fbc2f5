"""vfopt.plots: both figures are written, non-blank, for a plan and for a failed search."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from vfopt.model import FingerState
from vfopt.planning.base import PlanStatus
from vfopt.planning.registry import REGISTRY
from vfopt.plots import plot_finger_space, plot_hand
from vfopt.problem import Problem

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIG4 = Problem(FingerState(0.07, 0.075, 3), FingerState(0.12, 0.12, 0), name="fig4")
# d_L = 14 cm is beyond the 13 cm finger travel: the planner returns invalid_goal.
OUT_OF_TRAVEL = Problem(FingerState(0.07, 0.075, 3), FingerState(0.14, 0.12, 0), name="out-of-travel")


@pytest.fixture(scope="module")
def planner():
    return REGISTRY.create("wastar-smooth", epsilon=2, beta=0.1)


@pytest.fixture(scope="module")
def fig4_result(planner):
    result = planner.solve(FIG4)
    assert result.success and result.metrics.rotations == 1
    return result


@pytest.fixture(scope="module")
def invalid_result(planner):
    result = planner.solve(OUT_OF_TRAVEL)
    assert result.status is PlanStatus.INVALID_GOAL and not result.waypoints
    return result


def assert_png_drawn(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 0
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
    # Not blank: the pixels vary, and a fair share of them is not the white background.
    assert float(np.var(image[..., :3])) > 1e-3
    assert float((image[..., :3].mean(axis=-1) < 0.9).mean()) > 0.01


@pytest.mark.parametrize("plot", [plot_finger_space, plot_hand], ids=["finger_space", "hand"])
def test_writes_a_png_for_a_plan(plot, fig4_result, tmp_path):
    target = tmp_path / "nested" / "dir" / "fig4.png"
    written = plot(fig4_result, FIG4, target)
    assert written == target
    assert_png_drawn(written)


@pytest.mark.parametrize("plot", [plot_finger_space, plot_hand], ids=["finger_space", "hand"])
def test_writes_a_png_without_a_plan(plot, invalid_result, tmp_path):
    written = plot(invalid_result, OUT_OF_TRAVEL, str(tmp_path / "invalid.png"))
    assert isinstance(written, Path)
    assert_png_drawn(written)


def test_hand_every_waypoint_and_bad_every(fig4_result, tmp_path):
    assert_png_drawn(plot_hand(fig4_result, FIG4, tmp_path / "every.png", every=10))
    with pytest.raises(ValueError, match="expected every > 0"):
        plot_hand(fig4_result, FIG4, tmp_path / "bad.png", every=0)


def test_plots_open_no_pyplot_figure(fig4_result, tmp_path):
    """The figures are pyplot-free: nothing is left registered in pyplot's figure manager."""
    import sys

    before = None
    if "matplotlib.pyplot" in sys.modules:
        before = len(sys.modules["matplotlib.pyplot"].get_fignums())
    plot_finger_space(fig4_result, FIG4, tmp_path / "a.png")
    if before is not None:
        assert len(sys.modules["matplotlib.pyplot"].get_fignums()) == before


def _drawn(monkeypatch, draw):
    """The figure ``draw`` makes, caught before it is saved and cleared."""
    import vfopt.plots.plan as plan_plots

    caught = []
    monkeypatch.setattr(plan_plots, "save_figure", lambda fig, path: caught.append(fig) or Path(path))
    draw()
    (fig,) = caught
    return fig


def test_hand_view_draws_the_fingers_at_each_roll_and_at_the_slides_shown(fig4_result, tmp_path, monkeypatch):
    """Intermediate objects can be checked against fingers: outlines at each roll's start and end
    (two fingers each) and at each intermediate slide waypoint drawn."""
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon

    from vfopt.model import Mode
    from vfopt.plots.common import MODE_COLOURS

    fig = _drawn(monkeypatch, lambda: plot_hand(fig4_result, FIG4, tmp_path / "h.png", every=20))
    outlines = [p for p in fig.axes[0].patches if isinstance(p, Polygon) and p.get_facecolor()[3] == 0
                and len(p.get_xy()) == 5]  # four corners, closed: a finger (objects have a face or a "+")
    roll = [p for p in outlines if p.get_edgecolor() == to_rgba(MODE_COLOURS[Mode.ROTATE])]
    assert len(roll) >= 4 * fig4_result.metrics.rotations  # two fingers at the start and two at the end
    slides = [w for w in fig4_result.waypoints[1:-1] if w.action is not None and not w.action.is_rotation]
    dotted = [p for p in outlines if p.get_linestyle() == ":"]
    assert len(dotted) == 2 * len(slides[19::20])


def test_finger_space_legend_is_outside_the_axes(fig4_result, tmp_path, monkeypatch):
    fig = _drawn(monkeypatch, lambda: plot_finger_space(fig4_result, FIG4, tmp_path / "f.png"))
    assert fig.axes[0].get_legend() is None and len(fig.legends) == 1  # below the axes, not over the bands


def test_refined_hand_view_outlines_the_fingers_at_each_roll_and_halfway_through_each_slide(
        fig4_result, tmp_path, monkeypatch):
    pytest.importorskip("casadi")
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon

    import vfopt.plots.trajectory as trajectory_plots
    from vfopt.model import Mode
    from vfopt.optimize.refine import CasadiRefiner
    from vfopt.plots.common import MODE_COLOURS

    refined = CasadiRefiner().refine(FIG4, fig4_result)
    assert refined.trajectory.samples
    caught = []
    monkeypatch.setattr(trajectory_plots, "save_figure", lambda fig, path: caught.append(fig) or Path(path))
    trajectory_plots.plot_refined_hand(refined, FIG4, tmp_path / "r.png")
    (fig,) = caught
    modes = [s.mode for s in refined.trajectory.samples[1:]]
    runs = [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] is not m]  # the segments, in order
    outlines = [p for p in fig.axes[0].patches if isinstance(p, Polygon) and p.get_facecolor()[3] == 0]
    for mode in set(runs):
        drawn = [p for p in outlines if p.get_edgecolor() == to_rgba(MODE_COLOURS[mode])]
        shown = runs.count(mode) * (2 if mode is Mode.ROTATE else 1)  # a roll's start and end; a slide's middle
        assert len(drawn) == 3 * shown  # two fingers and the object at each
