"""Benchmark figures: time, path length and switches per solver (box plots), success rates (bars).

One panel per problem file (and one over all problems when there are several). Drawn
with :class:`matplotlib.figure.Figure` (no pyplot, no GUI, no global state); matplotlib
is imported inside the functions and its absence raises
:class:`~vfopt.errors.VfoptError` naming the ``pip install`` to run. Box plots show the
median, the interquartile box and whiskers at 1.5 IQR, over the same runs as the
summary table (time: every run; path length and switches: successful runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from vfopt.bench.summary import ALL_PROBLEMS, METRIC_BY_NAME, Summarizer
from vfopt.errors import VfoptError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

BOX_METRICS = (("time", "planning time", True), ("path_length", "object path length", False),
               ("switches", "friction switches", False))
"""(metric, title, log scale) of the box-plot figures."""


def _figure(width: float, height: float) -> Figure:
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise VfoptError("benchmark plots need matplotlib, which is not installed: pip install 'vfopt[plot]'") from exc
    return Figure(figsize=(width, height), layout="constrained")


def _panels(files: Sequence[str]) -> list[str]:
    return [*files, ALL_PROBLEMS] if len(files) > 1 else list(files)


def _label(file: str) -> str:
    return file if file == ALL_PROBLEMS else Path(file).stem


def plot_box(summarizer: Summarizer, metric: str, title: str, log: bool, path: str | Path) -> Path:
    """Box plots of ``metric`` per solver, a panel per problem file."""
    spec = METRIC_BY_NAME[metric]
    solvers = summarizer.solvers()
    panels = _panels(summarizer.problem_files())
    fig = _figure(max(4.0, 0.8 * len(solvers) + 1.5) * min(len(panels), 3), 3.6 * math.ceil(len(panels) / 3))
    axes = fig.subplots(math.ceil(len(panels) / 3), min(len(panels), 3), squeeze=False).ravel()
    for ax, file in zip(axes, panels):
        data = [[v * spec.scale for v in summarizer.values(file, s, metric)] for s in solvers]
        shown = [(s, d) for s, d in zip(solvers, data) if d]
        if shown:
            ax.boxplot([d for _, d in shown], showfliers=True)
            ax.set_xticks(range(1, len(shown) + 1), [s for s, _ in shown])
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        if log and shown and all(min(d) > 0 for _, d in shown):
            ax.set_yscale("log")
        _style(ax, f"{_label(file)}", f"{title} ({spec.unit})" if spec.unit else title)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    return _save(fig, path)


def plot_success(summarizer: Summarizer, path: str | Path) -> Path:
    """Success rate (exact or approximate plans / runs) per solver, bars grouped by problem file."""
    solvers = summarizer.solvers()
    panels = _panels(summarizer.problem_files())
    groups = {(g.problem_file, g.solver): g for g in summarizer.groups()}
    fig = _figure(max(5.0, 0.35 * len(panels) * max(1, len(solvers)) + 3.5), 3.8)
    ax = fig.subplots()
    width = 0.8 / max(1, len(solvers))
    for j, solver in enumerate(solvers):
        xs, heights = [], []
        for i, file in enumerate(panels):
            g = groups.get((file, solver))
            if g is not None and g.runs:
                xs.append(i + (j - (len(solvers) - 1) / 2) * width)
                heights.append(100.0 * g.success_rate)
        bars = ax.bar(xs, heights, width=width, label=solver)
        ax.bar_label(bars, fmt="%.0f", fontsize="x-small", padding=1)
    ax.set_xticks(range(len(panels)), [_label(f) for f in panels])
    ax.set_ylim(0, 110)
    fig.legend(fontsize="small", loc="outside right upper")
    _style(ax, "success rate (exact or approximate plan)", "success (%)")
    return _save(fig, path)


def write_plots(summarizer: Summarizer, out_dir: str | Path) -> list[Path]:
    """time.png, path_length.png, switches.png and success.png in ``out_dir``."""
    out = Path(out_dir)
    paths = [plot_box(summarizer, metric, title, log, out / f"{metric}.png") for metric, title, log in BOX_METRICS]
    paths.append(plot_success(summarizer, out / "success.png"))
    return paths


def _style(ax: Axes, title: str, ylabel: str) -> None:
    ax.set_title(title, fontsize="medium")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    for tick in ax.get_xticklabels():
        tick.set_rotation(30)
        tick.set_horizontalalignment("right")


def _save(fig: Figure, path: str | Path) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110)
    return target
