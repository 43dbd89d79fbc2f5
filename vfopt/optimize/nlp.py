r"""The NLP of one mode sequence, built once per sequence shape and re-solved with numbers.

Transcription (DESIGN.md, issue 3). For a sequence of segments (slides and rolls):

- a slide segment has N + 1 knots, uniform in time over its duration T_s (a decision
  variable); knot 0 is where the previous segment ended, knots 1..N are decision variables
  (the moving d: d_R in slide-on-right, d_L in slide-on-left; the other d is constant);
  each knot's angles and object pose are the closed form (:mod:`.casadi_model`), the
  touching corner chosen as the numpy closed form chooses it (the fingertip corner where
  the fingers converge; an ``if_else``, continuous across the change);
- a roll segment is fixed by its start state; its four-bar is sampled at
  phi_j = j 90 deg / M, j = 0..M (the same 31 samples as :func:`vfopt.model.roll.roll_feasible`
  for M = 30): closure, joint limits and no corner in a pad; each of its M intervals has
  its own duration;
- between two segments the hand switches friction (a constant ``friction_switch_s``) and
  re-seats the object onto the next chain (a duration variable: the configurations of two
  chains at one finger state differ);
- every interval a -> b of duration dt obeys :math:`|\theta_f(b) - \theta_f(a)| \le \omega\,dt`
  for both fingers; joint limits hold at every knot, finger travel at every state;
- the final state equals the goal (two equalities).

Parameters (not structure): start, goal, hand and object lengths, speed limit, switch time,
objective weights, the orientation label of every segment. So one built NLP serves every
problem with the same sequence of segment kinds;
:class:`NlpShape` is the cache key. Constraints that turn out not to depend on any decision
variable (a roll straight from the start, a coordinate no segment slides) are left out of
the NLP and checked numerically before solving.

Imports CasADi: imported only by :mod:`vfopt.optimize.refine` when a refinement runs.
"""

from __future__ import annotations

import contextlib
import enum
import io
import logging
import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from vfopt.errors import ConfigError
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.limits import MotionLimits
from vfopt.optimize import casadi_model as cm
from vfopt.optimize.buffered import BufferedFunction, zeros
from vfopt.optimize.interrupt import interrupts_kept
from vfopt.optimize.objective import Objective
from vfopt.optimize.segments import SegmentKind

log = logging.getLogger(__name__)

T_MAX_S = 1e3
"""Upper bound of every duration variable."""
ROLL_TAU_MIN_S = 1e-3
"""Lower bound of a roll interval's duration (the smoothness term divides by it)."""
SLIDE_DT_MIN_S = 1e-3
"""Lower bound of a slide's knot interval."""
LENGTH_EPS_M = 1e-6
"""Smoothing of |dx| in the path length (keeps its gradient finite at zero motion)."""
MARGIN = 1e-9
"""Inequality bounds are tightened by this much, so the solution holds the exact limits."""
CM = 0.01
D_SCALE_M = 0.01
"""The knots' d are decision variables in cm (x * D_SCALE_M metres): better scaled for IPOPT."""
SQP_MAX_ITER = 100
CONSISTENT_SLACK_RAD = 1e-6
"""How far the palm-side corner's solution may converge (the fingertip corner then lies
inside the other pad by about its extent x this, 2.5e-8 m for the reference cube)."""


class NlpSolver(enum.Enum):
    """The NLP solver behind the refiner."""

    IPOPT = "ipopt"
    SQPMETHOD = "sqpmethod"
    FATROP = "fatrop"


class _Bound(enum.Enum):
    COS = "cos"
    THETA_LEFT = "theta_left"
    THETA_RIGHT = "theta_right"
    TRAVEL = "travel"
    NONNEG = "nonneg"
    CONSISTENT = "consistent"
    NONPOS = "nonpos"
    ZERO = "zero"
    BASE_TIME = "base_time"
    BASE_LENGTH = "base_length"


_FAMILY = {
    _Bound.COS: "chain closure",
    _Bound.THETA_LEFT: "joint limits",
    _Bound.THETA_RIGHT: "joint limits",
    _Bound.TRAVEL: "finger travel",
    _Bound.NONNEG: "roll clearance (corners clear of the pads)",
    _Bound.CONSISTENT: "touching corner",
    _Bound.NONPOS: "finger speed limits",
    _Bound.ZERO: "the goal",
    _Bound.BASE_TIME: "no slower than the plan",
    _Bound.BASE_LENGTH: "no longer than the plan",
}
"""The constraint family of each bound, as a non-converged solve names it."""


class _Var(enum.Enum):
    TRAVEL = "travel"
    SLIDE_T = "slide_t"
    ROLL_TAU = "roll_tau"
    SWITCH_TAU = "switch_tau"


_BOUNDS = tuple(_Bound)
_VARS = tuple(_Var)


@dataclass(frozen=True, slots=True)
class NlpShape:
    """What fixes an NLP's structure: the segment kinds and the knot counts."""

    kinds: tuple[SegmentKind, ...]
    slide_knots: int = 12
    roll_intervals: int = 30

    def __post_init__(self) -> None:
        if not self.kinds:
            raise ConfigError("expected at least one segment, found an empty mode sequence")
        for a, b in zip(self.kinds, self.kinds[1:]):
            if a is b and not a.is_roll:
                raise ConfigError(f"expected no two consecutive {a.value} segments (they are one segment)")
        if self.slide_knots < 2:
            raise ConfigError(f"expected at least 2 knot intervals per slide, found {self.slide_knots}")
        if self.roll_intervals < 2:
            raise ConfigError(f"expected at least 2 intervals per roll, found {self.roll_intervals}")


@dataclass(frozen=True, slots=True)
class SampleInfo:
    """What a trajectory sample is, structurally: which segment, mode, and (for rolls) which phi."""

    segment: int  # -1 for the start sample before a leading roll
    mode: Mode
    roll_index: int  # phi index 1..M within a roll, 0 otherwise


@dataclass(frozen=True, slots=True)
class _Interval:
    a: int  # sample index
    b: int
    switch: bool  # a friction switch precedes the motion
    var: int  # index into x of the duration variable
    divisor: int  # the interval's duration is x[var] / divisor


@dataclass(frozen=True, slots=True)
class NlpData:
    """The numbers of one solve: the problem, the objective and the not-worse-than bounds."""

    model: KinematicModel
    limits: MotionLimits
    start: FingerState
    goal: FingerState
    objective: Objective
    quarter_turns: tuple[int, ...]  # orientation label at the start of each segment
    baseline_motion_s: float = math.inf
    baseline_length_m: float = math.inf


@dataclass(frozen=True, slots=True)
class NlpSolution:
    """A solved NLP's primal and dual values: the next warm start."""

    shape: NlpShape
    x: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True)
class NlpOutcome:
    """What one call of the solver gave (numbers only; the refiner turns it into a trajectory)."""

    success: bool
    return_status: str
    message: str
    x: np.ndarray
    objective: float
    iterations: int
    solve_time_s: float  # wall time of the solver call
    solver_time_s: float  # the solver's own wall time as it reports it (nan if it does not)
    function_time_s: float  # wall time in CasADi's function evaluations, as reported
    solution: NlpSolution | None
    trace: dict[str, np.ndarray]


@dataclass(frozen=True, slots=True)
class Precheck:
    """Constraints that depend on no decision variable, evaluated before solving."""

    ok: bool
    message: str


def default_options(solver: NlpSolver, time_limit_s: float, max_iterations: int) -> dict[str, Any]:
    """Quiet solver options with tight tolerances, as nlpsol expects them.

    ``calc_lam_p`` is off: the parameters' multipliers are an extra evaluation after the solve
    (0.15-0.2 ms of a 4.6 ms warm refine of Fig. 4 with sqpmethod, as much with IPOPT) that
    nothing reads; the solution, its multipliers and the objective are the same doubles without.
    """
    if solver is NlpSolver.IPOPT:
        return {
            "print_time": False,
            "record_time": True,
            "calc_lam_p": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "tol": 1e-8,
                "acceptable_tol": 1e-6,
                "constr_viol_tol": 1e-10,
                "max_iter": max_iterations,
                "max_wall_time": time_limit_s,
                # Measured over Fig. 4, Fig. 5, Table II and nearby goals (benchmarks/refine.py):
                # fewer iterations and fallbacks than the adaptive strategy on these NLPs. mu_init
                # from the guess at the fastest switch points (refine's timed_guess), on
                # problems/one_roll50 and the held-out random100, against 1e-2: Fig. 4 11 iterations
                # instead of 13; on the problems both solve, median 17 instead of 19 and mean 26.8
                # instead of 27.8 (random100), the same problems solved (50/50, 94/100); 1e-3 has
                # the same median and a worse mean and tail.
                "mu_strategy": "monotone",
                "mu_init": 3e-3,
                "bound_relax_factor": 0.0,
            },
        }
    if solver is NlpSolver.SQPMETHOD:
        return {
            "print_time": False,
            "record_time": True,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "calc_lam_p": False,
            # sqpmethod has no wall-time limit: fewer iterations bound its time instead
            # (it converges in about 10 on these NLPs, when it converges).
            "max_iter": min(max_iterations, SQP_MAX_ITER),
            "tol_pr": 1e-10,
            "tol_du": 1e-7,
            "qpsol": "qrqp",
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False},
            "error_on_fail": False,
        }
    return {
        "print_time": False,
        "structure_detection": "auto",
        "fatrop": {"print_level": 0, "max_iter": max_iterations, "tol": 1e-8},
    }


def merged_options(solver: NlpSolver, base: dict[str, Any], user: Mapping[str, object]) -> dict[str, Any]:
    """``user`` options over ``base``: plugin options (ipopt, fatrop) go into the plugin's dict."""
    options = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    plugin = solver.value if solver in (NlpSolver.IPOPT, NlpSolver.FATROP) else None
    for key, value in user.items():
        if plugin is not None and not key.startswith("casadi."):
            options.setdefault(plugin, {})[key] = value
        else:
            options[key.removeprefix("casadi.")] = value
    return options


def check_options(solver: NlpSolver, options: dict[str, Any]) -> None:
    """Raise ConfigError if CasADi or the solver rejects ``options`` (tried on a two-variable NLP)."""
    x = ca.SX.sym("x", 2)
    nlp = {"x": x, "f": (x[0] - 1) ** 2 + (x[1] - 2) ** 2, "g": x[0] + x[1]}
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            probe = ca.nlpsol("probe", solver.value, nlp, options)
            probe(x0=[0.0, 0.0], lbg=-10.0, ubg=10.0)
    except RuntimeError as exc:
        text = str(exc).strip().splitlines()
        detail = next((line for line in reversed(text) if line.strip()), "rejected")
        detail = re.sub(r"\S*\.(?:cpp|hpp):\d+:\s*", "", detail).strip()
        raise ConfigError(
            f"expected options that {solver.value} accepts, found one it rejects: {detail}",
            key="solver_options",
        ) from None


class SequenceNlp:
    """The NLP of one :class:`NlpShape`, built once (symbolic expressions, derivatives, solver)."""

    def __init__(self, shape: NlpShape, solver: NlpSolver, options: dict[str, Any],
                 warm_options: dict[str, Any] | None = None, safe: bool = False) -> None:
        started = time.perf_counter()
        self._safe = safe
        self.shape = shape
        self.solver_kind = solver
        self._options = options
        self._warm_options = warm_options
        self._build()
        self.build_time_s = time.perf_counter() - started

    # ------------------------------------------------------------------------------
    # Structure
    # ------------------------------------------------------------------------------
    def _build(self) -> None:
        shape = self.shape
        kinds = shape.kinds
        n_knots = shape.slide_knots
        m_roll = shape.roll_intervals

        # Parameters.
        p_list: list[Any] = []

        def param(name: str, n: int = 1) -> Any:
            sym = ca.SX.sym(name, n)
            self._p_index[name] = (sum(int(s.numel()) for s in p_list), n)
            p_list.append(sym)
            return sym

        self._p_index: dict[str, tuple[int, int]] = {}
        start = param("start", 2)
        goal = param("goal", 2)
        w_p = param("palm_width")
        f_w = param("finger_width")
        speed = param("speed")
        switch_s = param("switch_s")
        weights = param("weights", 3)
        along = param("along", len(kinds))
        across = param("across", len(kinds))
        turns = param("turns", len(kinds))
        slide_ids = [i for i, k in enumerate(kinds) if not k.is_roll]

        # Decision variables.
        x_list: list[Any] = []
        var_kind: list[_Var] = []

        x_offset: dict[str, int] = {}

        def var(name: str, n: int, kind: _Var) -> tuple[Any, int]:
            sym = ca.SX.sym(name, n)
            offset = len(var_kind)
            x_offset[name] = offset
            x_list.append(sym)
            var_kind.extend([kind] * n)
            return sym, offset

        g_rows: list[Any] = []
        g_bound: list[_Bound] = []
        g_label: list[str] = []

        def constrain(expr: Any, bound: _Bound, label: str) -> None:
            g_rows.append(expr)
            g_bound.append(bound)
            g_label.append(label)

        samples: list[dict[str, Any]] = []
        infos: list[SampleInfo] = []
        intervals: list[_Interval] = []
        smooth_terms: list[Any] = []

        def add_sample(chain: cm.Chain, d_left: Any, d_right: Any, info: SampleInfo) -> int:
            samples.append(
                {"chain": chain, "d_left": d_left, "d_right": d_right}
            )
            infos.append(info)
            return len(samples) - 1

        def limits(chain: cm.Chain, label: str) -> None:
            constrain(chain.cos_arg, _Bound.COS, f"{label}: closure (law-of-cosines argument)")
            constrain(chain.theta_left, _Bound.THETA_LEFT, f"{label}: theta_left")
            constrain(chain.theta_right, _Bound.THETA_RIGHT, f"{label}: theta_right")

        d_left, d_right = start[0], start[1]
        if kinds[0].is_roll:
            g0 = cm.Geometry(w_p, f_w, along[0], across[0])
            chain0 = cm.slide(g0, kinds[0].chain_mode is Mode.SLIDE_LEFT, d_left, d_right, turns[0], None, self._safe)
            add_sample(chain0, d_left, d_right, SampleInfo(-1, Mode.NONE, 0))

        for s, kind in enumerate(kinds):
            geometry = cm.Geometry(w_p, f_w, along[s], across[s])
            label = f"segment {s + 1} ({kind.value})"
            previous = len(samples) - 1
            switch = s > 0 and kinds[s - 1].mode.friction != kind.mode.friction
            if not kind.is_roll:
                scaled, _ = var(f"d{s}", n_knots, _Var.TRAVEL)
                moving = scaled * D_SCALE_M
                t_seg, t_index = var(f"T{s}", 1, _Var.SLIDE_T)
                left_moves = kind.moves_left
                knot_samples = []
                chains = []
                for j in range(n_knots + 1):
                    if j > 0:
                        if left_moves:
                            d_left = moving[j - 1]
                        else:
                            d_right = moving[j - 1]
                    chain = cm.slide(geometry, left_moves, d_left, d_right, turns[s], None, self._safe)
                    chains.append(chain)
                    limits(chain, f"{label} knot {j}")
                    constrain(chain.consistent, _Bound.CONSISTENT, f"{label} knot {j}: a far corner touches")
                    knot_samples.append(add_sample(chain, d_left, d_right, SampleInfo(s, kind.mode, 0)))
                if previous >= 0:
                    tau, tau_index = var(f"switch{s}", 1, _Var.SWITCH_TAU)
                    intervals.append(_Interval(previous, knot_samples[0], switch, tau_index, 1))
                for a, b in zip(knot_samples, knot_samples[1:]):
                    intervals.append(_Interval(a, b, False, t_index, n_knots))
                dt = t_seg / n_knots
                for j in range(1, n_knots):
                    for f in ("theta_left", "theta_right"):
                        acc = getattr(chains[j + 1], f) - 2.0 * getattr(chains[j], f) + getattr(chains[j - 1], f)
                        smooth_terms.append(acc * acc / (dt * dt * dt))
            else:
                ccw = kind is SegmentKind.ROLL_CCW
                tau, tau_offset = var(f"tau{s}", m_roll, _Var.ROLL_TAU)
                phis = np.linspace(0.0, math.pi / 2.0, m_roll + 1)
                shift_left, shift_right = cm.roll_shift(geometry, ccw)
                end_left, end_right = d_left + shift_left, d_right + shift_right
                constrain(end_left, _Bound.TRAVEL, f"{label}: d_left at its end")
                constrain(end_right, _Bound.TRAVEL, f"{label}: d_right at its end")
                roll_samples = [previous]
                for j, phi in enumerate(phis):
                    point = cm.roll(geometry, ccw, d_left, d_right, turns[s], float(phi), self._safe)
                    where = f"{label} phi {math.degrees(phi):.0f} deg"
                    limits(point.chain, where)
                    if j == 0:
                        continue
                    for corner, gap in zip("ABC", point.gaps):
                        constrain(gap, _Bound.NONNEG, f"{where}: corner {corner} clear of the pad")
                    at_end = j == m_roll
                    roll_samples.append(
                        add_sample(
                            point.chain,
                            end_left if at_end else d_left,
                            end_right if at_end else d_right,
                            SampleInfo(s, Mode.ROTATE, j),
                        )
                    )
                for j, (a, b) in enumerate(zip(roll_samples, roll_samples[1:])):
                    intervals.append(_Interval(a, b, switch and j == 0, tau_offset + j, 1))
                for j in range(2, m_roll):
                    # Finger speed on consecutive roll intervals j-1 and j (the first, re-seat, interval excluded).
                    a, b, c = roll_samples[j - 1], roll_samples[j], roll_samples[j + 1]
                    t1, t2 = tau[j - 1], tau[j]
                    for f in ("theta_left", "theta_right"):
                        v1 = (getattr(samples[b]["chain"], f) - getattr(samples[a]["chain"], f)) / t1
                        v2 = (getattr(samples[c]["chain"], f) - getattr(samples[b]["chain"], f)) / t2
                        smooth_terms.append((v2 - v1) ** 2 / (0.5 * (t1 + t2)))
                d_left, d_right = end_left, end_right

        constrain(d_left - goal[0], _Bound.ZERO, "the final d_left equals the goal's")
        constrain(d_right - goal[1], _Bound.ZERO, "the final d_right equals the goal's")

        x = ca.vertcat(*x_list)
        p = ca.vertcat(*p_list)

        # Time, speed limits, path length.
        durations = []
        length_terms = []
        for interval in intervals:
            duration = x[interval.var] / interval.divisor
            durations.append(duration)
            ca_ = samples[interval.a]["chain"]
            cb = samples[interval.b]["chain"]
            for f in ("theta_left", "theta_right"):
                delta = getattr(cb, f) - getattr(ca_, f)
                constrain(delta - speed * duration, _Bound.NONPOS, f"speed of {f} into sample {interval.b}")
                constrain(-delta - speed * duration, _Bound.NONPOS, f"speed of {f} into sample {interval.b}")
            dx, dy = cb.x - ca_.x, cb.y - ca_.y
            length_terms.append(ca.sqrt(dx * dx + dy * dy + LENGTH_EPS_M**2) - LENGTH_EPS_M)
        motion = ca.sum1(ca.vertcat(*durations))
        length = ca.sum1(ca.vertcat(*length_terms))
        smooth = ca.sum1(ca.vertcat(*smooth_terms)) if smooth_terms else ca.SX(0)
        constrain(motion, _Bound.BASE_TIME, "motion time not above the baseline's")
        constrain(length, _Bound.BASE_LENGTH, "path length not above the baseline's")
        objective = weights[0] * motion + weights[1] * length / CM + weights[2] * smooth

        # Times of the samples.
        times: list[Any] = [ca.SX(0)] * len(samples)
        for interval, duration in zip(intervals, durations):
            times[interval.b] = times[interval.a] + duration + (switch_s if interval.switch else 0.0)

        g_all = ca.vertcat(*g_rows)
        jac = ca.jacobian_sparsity(g_all, x)
        depends = np.zeros(g_all.numel(), dtype=bool)
        depends[np.asarray(jac.row(), dtype=int)] = True
        keep = np.flatnonzero(depends)
        const = np.flatnonzero(~depends)
        self._g_bound = [g_bound[i] for i in keep]
        self._g_label = [g_label[i] for i in keep]
        self._const_bound = [g_bound[i] for i in const]
        self._const_label = [g_label[i] for i in const]
        self._g_codes = np.array([_BOUNDS.index(t) for t in self._g_bound], dtype=np.intp)
        self._const_codes = np.array([_BOUNDS.index(t) for t in self._const_bound], dtype=np.intp)
        self._const_margin = np.array([0.0 if t is _Bound.ZERO else MARGIN for t in self._const_bound])
        g = g_all[keep.tolist()] if keep.size else ca.SX(0, 1)
        const_g = g_all[const.tolist()] if const.size else ca.SX(0, 1)
        self._const_g = BufferedFunction(ca.Function("const_g", [p], [const_g]))
        # The parameters the constants depend on (the start, the geometry; the goal where a coordinate
        # that no segment slides must equal it):
        # the precheck's answer is a function of those and of the bounds.
        # (symvar: every symbol in the expressions, also those only in a condition, where a
        # Jacobian's sparsity would miss them)
        used = {v.name() for v in ca.symvar(const_g)}
        self._const_p = np.array([i for i in range(p.numel()) if p[i].name() in used], dtype=np.intp)
        self._precheck_memo: tuple[Any, Precheck] | None = None

        self._x = x
        self._p = p
        self._var_kind = var_kind
        self._x_codes = np.array([_VARS.index(kind) for kind in var_kind], dtype=np.intp)
        self.n_x = int(x.numel())
        self.n_g = int(g.numel())
        self.n_p = int(p.numel())
        self.samples = tuple(infos)
        self._interval_arrays = (
            np.array([i.a for i in intervals], dtype=np.intp),
            np.array([i.b for i in intervals], dtype=np.intp),
            np.array([i.var for i in intervals], dtype=np.intp),
            np.array([i.divisor for i in intervals], dtype=float),
        )
        self._var_kind_index = {
            kind: np.array([i for i, k in enumerate(var_kind) if k is kind], dtype=np.intp) for kind in _VARS
        }
        self._slide_ids = tuple(slide_ids)
        self._slide_offsets = {i: x_offset[f"d{i}"] for i in slide_ids}
        trace_out = {
            "t": ca.vertcat(*times),
            "theta_left": ca.vertcat(*[smp["chain"].theta_left for smp in samples]),
            "theta_right": ca.vertcat(*[smp["chain"].theta_right for smp in samples]),
            "x": ca.vertcat(*[smp["chain"].x for smp in samples]),
            "y": ca.vertcat(*[smp["chain"].y for smp in samples]),
            "yaw": ca.vertcat(*[smp["chain"].yaw for smp in samples]),
            "d_left": ca.vertcat(*[smp["d_left"] for smp in samples]),
            "d_right": ca.vertcat(*[smp["d_right"] for smp in samples]),
            "motion_s": motion,
            "length_m": length,
            "smooth": smooth,
            "objective": objective,
        }
        self._trace_names = list(trace_out)
        sizes = [int(v.numel()) for v in trace_out.values()]
        self._trace_slices = [slice(a, a + n) for a, n in zip(np.cumsum([0, *sizes[:-1]]).tolist(), sizes)]
        # One output, sliced by name.
        self._trace = BufferedFunction(ca.Function("trace", [x, p], [ca.vertcat(*trace_out.values())]))
        nlp = {"x": x, "p": p, "f": objective, "g": g}
        self._nlp = nlp
        self._solver = self._make_solver(self._options)
        self._warm_solver: BufferedFunction | None = None
        self._no_lam_x = zeros(self.n_x)  # the multipliers of a solve that has none to start from
        self._no_lam_g = zeros(self.n_g)
        # The last bounds computed, by what they depend on (a warm refine asks again for the same):
        # read-only arrays, so a caller cannot change the next solve's.
        self._bounds_memo: tuple[Any, Any] | None = None
        self._const_bounds_memo: tuple[Any, Any] | None = None

    def _make_solver(self, options: dict[str, Any]) -> BufferedFunction:
        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            # The buffer's memory is made here too: qpOASES prints its banner for each new one.
            solver = BufferedFunction(
                ca.nlpsol(f"refine_{len(self.shape.kinds)}", self.solver_kind.value, self._nlp, options),
                statistics=True,
            )
        if buffer.getvalue().strip():
            log.debug("%s build output: %s", self.solver_kind.value, buffer.getvalue().strip())
        return solver

    # ------------------------------------------------------------------------------
    # Numbers
    # ------------------------------------------------------------------------------
    def parameters(self, data: NlpData) -> np.ndarray:
        kinds = self.shape.kinds
        if len(data.quarter_turns) != len(kinds):
            raise ValueError(f"expected {len(kinds)} orientation labels, found {len(data.quarter_turns)}")
        model, limits, objective = data.model, data.limits, data.objective
        p = np.zeros(self.n_p)

        def put(name: str, values: Sequence[float] | np.ndarray) -> None:
            offset, n = self._p_index[name]
            p[offset : offset + n] = np.asarray(values, dtype=float).ravel()

        put("start", [data.start.d_left_m, data.start.d_right_m])
        put("goal", [data.goal.d_left_m, data.goal.d_right_m])
        put("palm_width", [model.hand.palm_width_m])
        put("finger_width", [model.hand.finger_width_m])
        put("speed", [limits.max_finger_speed_rad_s])
        put("switch_s", [limits.friction_switch_s])
        put("weights", [objective.time, objective.length, objective.smooth])
        extents = [model.obj.extents(k) for k in data.quarter_turns]
        put("along", [e[0] for e in extents])
        put("across", [e[1] for e in extents])
        put("turns", list(data.quarter_turns))
        return p

    def bounds(self, data: NlpData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg): they depend on the hand and the not-worse bounds only (read-only arrays)."""
        hand = data.model.hand
        key = (hand, data.baseline_motion_s, data.baseline_length_m)
        if self._bounds_memo is not None and self._bounds_memo[0] == key:
            return self._bounds_memo[1]
        by_kind = {
            _Var.TRAVEL: (hand.travel_min_m / D_SCALE_M, hand.travel_max_m / D_SCALE_M),
            _Var.SLIDE_T: (SLIDE_DT_MIN_S * self.shape.slide_knots, T_MAX_S),
            _Var.ROLL_TAU: (ROLL_TAU_MIN_S, T_MAX_S),
            _Var.SWITCH_TAU: (0.0, T_MAX_S),
        }
        low = np.array([by_kind[kind][0] for kind in _VARS])
        high = np.array([by_kind[kind][1] for kind in _VARS])
        lbg, ubg = self._g_bounds(self._g_codes, data)
        out = (low[self._x_codes], high[self._x_codes], lbg, ubg)
        for array in out:
            array.setflags(write=False)
        self._bounds_memo = (key, out)
        return out

    @staticmethod
    def _g_bounds(codes: np.ndarray, data: NlpData) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of constraints whose tags are ``_BOUNDS[codes]`` (one table lookup per tag kind)."""
        hand = data.model.hand
        table = {
            _Bound.COS: (-1.0 + MARGIN, 1.0 - MARGIN),
            _Bound.THETA_LEFT: (hand.left_range.min_rad + MARGIN, hand.left_range.max_rad - MARGIN),
            _Bound.THETA_RIGHT: (hand.right_range.min_rad + MARGIN, hand.right_range.max_rad - MARGIN),
            _Bound.TRAVEL: (hand.travel_min_m, hand.travel_max_m),
            _Bound.NONNEG: (MARGIN, math.inf),
            # Not tightened: at the corner change the value goes to 0 from the palm-corner
            # side and jumps to 1 beyond it; a margin would stop knots from crossing.
            _Bound.CONSISTENT: (-CONSISTENT_SLACK_RAD, math.inf),
            _Bound.NONPOS: (-math.inf, 0.0),
            _Bound.ZERO: (0.0, 0.0),
            _Bound.BASE_TIME: (-math.inf, data.baseline_motion_s),
            _Bound.BASE_LENGTH: (-math.inf, data.baseline_length_m),
        }
        low = np.array([table[t][0] for t in _BOUNDS], dtype=float)
        high = np.array([table[t][1] for t in _BOUNDS], dtype=float)
        return low[codes], high[codes]

    def precheck(self, data: NlpData, p: np.ndarray) -> Precheck:
        """Evaluate the constraints that no decision variable can change."""
        if not self._const_bound:
            return Precheck(True, "")
        key = (data.model.hand, data.baseline_motion_s, data.baseline_length_m)  # what the bounds depend on
        # The same parameters the constants depend on and the same bounds: the same answer (a warm
        # refine toward another goal from the same start asks again).
        memo_key = (np.asarray(p, dtype=float)[self._const_p].tobytes(), key)
        if self._precheck_memo is not None and self._precheck_memo[0] == memo_key:
            return self._precheck_memo[1]
        answer = self._precheck(data, p, key)
        self._precheck_memo = (memo_key, answer)
        return answer

    def _precheck(self, data: NlpData, p: np.ndarray, key: tuple[Any, ...]) -> Precheck:
        values = self._const_g(p)[0]
        if self._const_bounds_memo is None or self._const_bounds_memo[0] != key:
            self._const_bounds_memo = (key, self._g_bounds(self._const_codes, data))
        low, high = self._const_bounds_memo[1]
        # Constants need no margin: compare with the exact limits (and a hair of round-off),
        # the same sums as a loop over the constants would make, on arrays.
        slack = 1e-9
        margin = self._const_margin
        outside = ~(((low - margin) - slack <= values) & (values <= (high + margin) + slack))
        for i in np.flatnonzero(outside)[:1]:
            label, value, lo, hi = self._const_label[i], values[i], low[i], high[i]
            return Precheck(False, f"{label}: {value:.6g} is outside [{lo:.6g}, {hi:.6g}] whatever the switch points")
        return Precheck(True, "")

    def evaluate(self, x: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        out = self._trace(x, p)[0]
        return {name: out[part] for name, part in zip(self._trace_names, self._trace_slices)}

    def guess(self, data: NlpData, knots: Sequence[np.ndarray]) -> np.ndarray:
        """x0 from the moving d at knots 1..N of each slide; durations the least the speed allows."""
        x0 = np.ones(self.n_x)
        for i, values in zip(self._slide_ids, knots):
            offset = self._slide_offsets[i]
            x0[offset : offset + self.shape.slide_knots] = np.asarray(values) / D_SCALE_M
        p = self.parameters(data)
        trace = self.evaluate(x0, p)
        speed = data.limits.max_finger_speed_rad_s
        a, b, var, divisor = self._interval_arrays
        left = np.abs(trace["theta_left"][b] - trace["theta_left"][a])
        right = np.abs(trace["theta_right"][b] - trace["theta_right"][a])
        # On arrays, what a loop over the intervals computed with Python's max: max(u, v) is
        # v where v > u, else u (a NaN move leaves the duration as it was: fmax).
        move = np.where(right > left, right, left)
        needed = np.zeros(self.n_x)
        np.fmax.at(needed, var, move / speed * divisor)
        scaled = needed * (1.0 + 1e-6)
        floors = ((_Var.SLIDE_T, SLIDE_DT_MIN_S * self.shape.slide_knots * 2), (_Var.ROLL_TAU, ROLL_TAU_MIN_S * 2))
        for kind, floor in floors:
            at = self._var_kind_index[kind]
            x0[at] = np.where(floor > scaled[at], floor, scaled[at])
        at = self._var_kind_index[_Var.SWITCH_TAU]
        x0[at] = scaled[at] + 1e-6
        return x0

    def slide_knots_of(self, x: np.ndarray) -> list[np.ndarray]:
        n = self.shape.slide_knots
        return [x[self._slide_offsets[i] : self._slide_offsets[i] + n] * D_SCALE_M for i in self._slide_ids]

    def solve(
        self, data: NlpData, x0: np.ndarray, warm: NlpSolution | None = None, p: np.ndarray | None = None
    ) -> NlpOutcome:
        """Solve from ``x0`` (and ``warm``'s multipliers); ``p`` is ``parameters(data)`` when the caller has it."""
        if p is None:
            p = self.parameters(data)
        lbx, ubx, lbg, ubg = self.bounds(data)
        x0 = np.clip(x0, lbx, ubx)
        # Without a warm start the multipliers start at zero (what CasADi reads for unset ones).
        lam_x0, lam_g0 = self._no_lam_x, self._no_lam_g
        solver = self._solver
        if warm is not None and warm.shape == self.shape and warm.lam_g.size == self.n_g:
            lam_x0, lam_g0 = warm.lam_x, warm.lam_g
            if self._warm_options is not None:
                if self._warm_solver is None:
                    self._warm_solver = self._make_solver(self._warm_options)
                solver = self._warm_solver
        buffer = io.StringIO()
        started = time.perf_counter()
        try:
            with interrupts_kept(), contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
                # nlpsol's inputs (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0) and outputs
                # (x, f, g, lam_x, lam_g, lam_p), in CasADi's order.
                x, f, _, lam_x, lam_g, _ = solver(x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0)
        except RuntimeError as exc:
            elapsed = time.perf_counter() - started
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            return NlpOutcome(False, "exception", f"the solver raised: {first}", x0, math.nan, 0, elapsed,
                              math.nan, math.nan, None, {})
        elapsed = time.perf_counter() - started
        if buffer.getvalue().strip():
            log.debug("%s output: %s", self.solver_kind.value, buffer.getvalue().strip()[-2000:])
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        success = bool(stats.get("success", False)) or status in ("Solved_To_Acceptable_Level",)
        iterations = int(stats.get("iter_count", 0) or 0)
        function_time = sum(float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_"))
        solver_time = float(stats.get("t_wall_total", math.nan))
        solution = NlpSolution(self.shape, x, lam_x, lam_g)
        finite = bool(np.all(np.isfinite(x)))
        trace = self.evaluate(x, p) if finite else {}
        message = f"{self.solver_kind.value}: {status}, {iterations} iterations"
        return NlpOutcome(
            success and finite,
            status,
            message,
            x,
            float(f[0]) if finite else math.nan,
            iterations,
            elapsed,
            solver_time,
            function_time,
            solution if finite else None,
            trace,
        )

    def violated_families(self, data: NlpData, x: np.ndarray, p: np.ndarray, tol: float = 1e-7) -> list[str]:
        """Which kinds of constraint ``x`` violates (by more than ``tol``), each with how many
        and the worst violation, worst family first: what a message says did not converge."""
        g = ca.Function("g", [self._x, self._p], [self._nlp["g"]])
        values = np.asarray(g(x, p), dtype=float).ravel()
        low, high = self._g_bounds(self._g_codes, data)
        excess = np.maximum(low - values, values - high)
        worst: dict[str, tuple[int, float]] = {}
        for i in np.flatnonzero(excess > tol):
            family = _FAMILY[self._g_bound[i]]
            count, largest = worst.get(family, (0, 0.0))
            worst[family] = (count + 1, max(largest, float(excess[i])))
        ranked = sorted(worst.items(), key=lambda item: -item[1][1])
        return [f"{family} ({count} violated, worst by {largest:.2g})" for family, (count, largest) in ranked]

    def violated_labels(self, data: NlpData, x: np.ndarray, p: np.ndarray, limit: int = 3) -> list[str]:
        """Labels of the NLP constraints ``x`` violates (for messages)."""
        g = ca.Function("g", [self._x, self._p], [self._nlp["g"]])
        values = np.asarray(g(x, p), dtype=float).ravel()
        low, high = self._g_bounds(self._g_codes, data)
        bad = np.flatnonzero((values < low - 1e-7) | (values > high + 1e-7))
        return [f"{self._g_label[i]} ({values[i]:.4g})" for i in bad[:limit]]
