"""Benchmark figures: time, path length and switches per solver (box plots), success rates (bars),
cost and bound against time (the plans each run published, ``anytime.png``).

One panel per problem file (and one over all problems when there are several). Drawn
with :class:`matplotlib.figure.Figure` (no pyplot, no GUI, no global state); matplotlib
is imported inside the functions and its absence raises
:class:`~vfopt.errors.VfoptError` naming the ``pip install`` to run. Box plots show the
median, the interquartile box and whiskers at 1.5 IQR, over the same runs as the
summary table (time: every run; path length and switches: successful runs).
"""

from __future__ import annotations

import math
import statistics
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


def plot_anytime(summarizer: Summarizer, path: str | Path) -> Path:
    """Cost and bound against time, a panel per solver: the plans each run published.

    Cost is over the run's own last cost (every run ends at 1), so the curve shows how fast
    a solver's plans improve; the bound is the proven factor over the optimal lattice cost
    (cost <= bound x optimal). Thin lines: each run (step functions, from its first plan);
    thick: the median over the runs that have a plan by then. A solver that publishes once
    (every planner but ``arastar``) is a single step per run.
    """
    solvers = [s for s in summarizer.solvers() if summarizer.traces(s)]
    columns = min(max(len(solvers), 1), 3)
    fig = _figure(4.2 * columns, 3.4 * math.ceil(max(len(solvers), 1) / columns))
    axes = fig.subplots(math.ceil(max(len(solvers), 1) / columns), columns, squeeze=False).ravel()
    if not solvers:
        axes[0].text(0.5, 0.5, "no run published a plan", ha="center", va="center", transform=axes[0].transAxes)
    for ax, solver in zip(axes, solvers):
        traces = summarizer.traces(solver)
        times = sorted({t for trace in traces for t, _, _ in trace if t > 0})
        grid = _log_grid(times)
        costs, bounds = [], []
        for trace in traces:
            final = trace[-1][1]
            t = [max(x[0], grid[0]) for x in trace] + [grid[-1]]
            ratio = [x[1] / final if final > 0 else 1.0 for x in trace]
            bound = [math.nan if x[2] is None else x[2] for x in trace]
            ax.step(t, [*ratio, ratio[-1]], where="post", color="C0", alpha=0.15, linewidth=0.8)
            ax.step(t, [*bound, bound[-1]], where="post", color="C1", alpha=0.15, linewidth=0.8, linestyle="--")
            costs.append(_sampled(trace, grid, ratio))
            bounds.append(_sampled(trace, grid, bound))
        ax.plot(grid, _median(costs), color="C0", linewidth=2.0, label="cost / final cost")
        ax.plot(grid, _median(bounds), color="C1", linewidth=2.0, linestyle="--", label="bound")
        ax.set_xscale("log")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize="x-small")
        ax.set_title(f"{solver} ({len(traces)} runs)", fontsize="medium")
        ax.set_ylabel("cost ratio, bound")
        ax.grid(True, alpha=0.3)
    for ax in axes[max(len(solvers), 1):]:
        ax.set_visible(False)
    return _save(fig, path)


def _log_grid(times: Sequence[float]) -> list[float]:
    if not times:
        return [1e-4, 1.0]
    low, high = times[0], max(times[-1], times[0] * 1.01)
    return [low * (high / low) ** (i / 99) for i in range(100)]


def _sampled(trace: Sequence[tuple[float, float, float | None]], grid: Sequence[float],
             values: Sequence[float]) -> list[float]:
    """``values[i]`` (one per plan of ``trace``) current at each grid time (nan before the first plan)."""
    out, j = [], -1
    for t in grid:
        while j + 1 < len(trace) and trace[j + 1][0] <= t:
            j += 1
        out.append(values[j] if j >= 0 else math.nan)
    return out


def _median(rows: Sequence[Sequence[float]]) -> list[float]:
    """The median of each column over the rows that have a value there."""
    out = []
    for column in zip(*rows):
        values = [v for v in column if not math.isnan(v)]
        out.append(statistics.median(values) if values else math.nan)
    return out


def write_plots(summarizer: Summarizer, out_dir: str | Path) -> list[Path]:
    """time.png, path_length.png, switches.png, success.png and anytime.png in ``out_dir``."""
    out = Path(out_dir)
    paths = [plot_box(summarizer, metric, title, log, out / f"{metric}.png") for metric, title, log in BOX_METRICS]
    paths.append(plot_success(summarizer, out / "success.png"))
    paths.append(plot_anytime(summarizer, out / "anytime.png"))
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
