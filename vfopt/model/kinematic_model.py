"""The kinematic model of one hand holding one object: scalar API over the closed forms."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.errors import InfeasibleStateError
from vfopt.lazy import lazy_module
from vfopt.model import kinematics, roll
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, HandGeometry, Rectangle
from vfopt.model.kinematics import ChainArrays
from vfopt.model.state import Configuration, FingerState, Mode, ObjectPose

if TYPE_CHECKING:
    import numpy as np
else:
    np = lazy_module("numpy")

SLIDING_MODES = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)
TRAVEL_TOL_M = 1e-9
"""Slack of the finger-travel check, the same as the vectorised one (lattice round-off)."""


def _cm(x_m: float) -> str:
    return f"{x_m * 100:.2f} cm"


def _deg(x_rad: float) -> str:
    return f"{math.degrees(x_rad):.1f} deg"


@dataclass(frozen=True, slots=True)
class KinematicModel:
    """A hand and the object it holds, as the planner (or the plant) believes them."""

    hand: HandGeometry = field(default=REFERENCE_HAND)
    obj: Rectangle = field(default=REFERENCE_OBJECT)

    # -- sliding modes -------------------------------------------------------------
    def chain(self, state: FingerState, mode: Mode) -> ChainArrays:
        return kinematics.chain(self.hand, self.obj, mode, state.d_left_m, state.d_right_m, state.quarter_turns)

    def is_feasible(self, state: FingerState, mode: Mode) -> bool:
        return not self.violations(state, mode)

    def travel_violations(self, state: FingerState) -> tuple[str, ...]:
        """d_L or d_R outside finger travel (or not finite), saying by how much; empty if within."""
        hand = self.hand
        found: list[str] = []
        for name, d in (("d_left", state.d_left_m), ("d_right", state.d_right_m)):
            if not math.isfinite(d):
                found.append(f"{name} is not a finite number")
            elif d < hand.travel_min_m - TRAVEL_TOL_M:
                found.append(
                    f"{name} = {_cm(d)} is below finger travel {_cm(hand.travel_min_m)} by {_cm(hand.travel_min_m - d)}"
                )
            elif d > hand.travel_max_m + TRAVEL_TOL_M:
                found.append(
                    f"{name} = {_cm(d)} exceeds finger travel {_cm(hand.travel_max_m)} by {_cm(d - hand.travel_max_m)}"
                )
        return tuple(found)

    def violations(self, state: FingerState, mode: Mode) -> tuple[str, ...]:
        """Each violated limit of ``state`` in ``mode``, saying by how much; empty if feasible."""
        found = list(self.travel_violations(state))
        if found:
            return tuple(found)
        hand = self.hand
        cos_arg, theta_left, theta_right = kinematics.chain_angles(
            hand, self.obj, mode, state.d_left_m, state.d_right_m, state.quarter_turns
        )
        if not abs(cos_arg) <= 1.0:
            return (
                f"no closed chain in {mode.value}: the fingers cannot both touch the object "
                f"(law-of-cosines argument {cos_arg:.3f}, needs |.| <= 1)",
            )
        for name, theta, limits in (
            ("theta_left", theta_left, hand.left_range),
            ("theta_right", theta_right, hand.right_range),
        ):
            if theta < limits.min_rad - 1e-9:
                low, by = _deg(limits.min_rad), _deg(limits.min_rad - theta)
                found.append(f"{name} = {_deg(theta)} is below its joint limit {low} by {by}")
            elif theta > limits.max_rad + 1e-9:
                high, by = _deg(limits.max_rad), _deg(theta - limits.max_rad)
                found.append(f"{name} = {_deg(theta)} exceeds its joint limit {high} by {by}")
        return tuple(found)

    def configuration(self, state: FingerState, mode: Mode) -> Configuration:
        """Finger angles and object pose of ``state`` in a sliding ``mode``.

        Raises :class:`InfeasibleStateError` naming each violated limit.
        """
        problems = self.violations(state, mode)
        if problems:
            raise InfeasibleStateError(f"state {_describe(state)} is infeasible: " + "; ".join(problems))
        return _configuration(self.chain(state, mode), state, mode)

    def goal_configuration(self, state: FingerState) -> Configuration:
        """The configuration a goal finger state stands for: what every controller aims at.

        A finger state has one object pose per sliding chain (they differ by a few mm);
        a goal's is the slide-on-right chain's, as for a Cartesian goal in a problem file
        (``mode = "slide_right"``, the default), or the slide-on-left chain's where only
        that one is feasible. Raises :class:`InfeasibleStateError` when neither is.
        """
        for mode in SLIDING_MODES:
            if self.is_feasible(state, mode):
                return self.configuration(state, mode)
        return self.configuration(state, Mode.SLIDE_RIGHT)  # raises, naming the violated limits

    def feasible_modes(self, state: FingerState) -> tuple[Mode, ...]:
        return tuple(m for m in SLIDING_MODES if self.is_feasible(state, m))

    def jacobian(self, state: FingerState, mode: Mode) -> np.ndarray:
        """(dx, dy, dyaw) per rad of the sticking finger, see :func:`kinematics.object_jacobian`."""
        sol = self.chain(state, mode)
        return kinematics.object_jacobian(
            self.hand, self.obj, mode, sol, state.d_left_m, state.d_right_m, state.quarter_turns
        )

    # -- inverse -------------------------------------------------------------------
    def state_from_position(
        self, x_m: float, y_m: float, quarter_turns: int, mode: Mode, *, within_travel: bool = True
    ) -> FingerState:
        """The finger state that puts the object's centre at (x, y) in a sliding ``mode``.

        Closed form: in slide-on-right mode the centre is R(theta_L) v with
        v = (d_L - h/2, -(f_w + a/2)), so |c| fixes d_L and the angle of c fixes theta_L;
        the touching far corner then fixes d_R. Slide-on-left is the mirror image.

        The closed form has a solution far beyond the fingers' ends; with ``within_travel``
        (the default) a state whose d_L or d_R lies outside finger travel raises
        :class:`InfeasibleStateError` saying which and by how much. ``within_travel=False``
        returns it anyway (an estimator that wants the nearest reading, a problem file whose
        start a planner reports as ``invalid_start``). Joint limits are not checked here:
        :meth:`violations` does.
        """
        state = self._state_from_position(x_m, y_m, quarter_turns, mode)
        if within_travel:
            outside = self.travel_violations(state)
            if outside:
                raise InfeasibleStateError(
                    f"object centre ({_cm(x_m)}, {_cm(y_m)}) in {mode.value} needs {'; '.join(outside)}"
                )
        return state

    def _state_from_position(self, x_m: float, y_m: float, quarter_turns: int, mode: Mode) -> FingerState:
        if mode is Mode.SLIDE_LEFT:
            # the mirror image, with this model: the closed form below reads only the hand's widths, which the
            # mirror keeps (a mirrored model of its own to solve it on cost a fifth of the solve)
            image = self._state_from_position(self.hand.palm_width_m - x_m, y_m, -quarter_turns, Mode.SLIDE_RIGHT)
            return FingerState(image.d_right_m, image.d_left_m, quarter_turns % 4)
        if mode is not Mode.SLIDE_RIGHT:
            raise ValueError(f"expected a sliding mode, found {mode}")
        hand = self.hand
        along, across = self.obj.extents(quarter_turns)
        offset = hand.finger_width_m + across / 2.0
        r_sq = x_m * x_m + y_m * y_m
        if r_sq <= offset * offset:
            raise InfeasibleStateError(
                f"object centre ({_cm(x_m)}, {_cm(y_m)}) is closer to the left pivot than the pad allows"
            )
        d_left = along / 2.0 + math.sqrt(r_sq - offset * offset)
        theta_left = math.atan2(y_m, x_m) + math.atan2(offset, d_left - along / 2.0)
        c, s = math.cos(theta_left), math.sin(theta_left)
        w_p, f_w = hand.palm_width_m, hand.finger_width_m
        candidates = []
        for sigma, tau in self.obj.far_vertices(quarter_turns):
            qa, qb = d_left + sigma, -(f_w + tau)
            px, py = c * qa - s * qb - w_p, s * qa + c * qb
            pad_sq = px * px + py * py - f_w * f_w
            if pad_sq <= 0.0:
                continue
            pad = math.sqrt(pad_sq)
            theta_right = math.atan2(py, px) - math.atan2(f_w, pad)
            candidates.append((sigma, pad, theta_right))
        # The touching corner is the fingertip one where the fingers converge, the palm
        # one where they diverge; with parallel fingers both touch and give the same d.
        for sigma, pad, theta_right in candidates:
            if (theta_right >= theta_left - 1e-12) if sigma == 0.0 else (theta_right <= theta_left + 1e-12):
                return FingerState(d_left, pad - sigma, quarter_turns % 4)
        raise InfeasibleStateError(
            f"no finger state puts the object centre at ({_cm(x_m)}, {_cm(y_m)}) in {mode.value}"
        )

    # -- rotation ------------------------------------------------------------------
    def roll_feasible(self, state: FingerState, ccw: bool) -> bool:
        return bool(roll.roll_feasible(self.hand, self.obj, ccw, state.d_left_m, state.d_right_m, state.quarter_turns))

    def roll_end(self, state: FingerState, ccw: bool) -> FingerState:
        dl, dr, dk = roll.roll_shift(self.obj, ccw, state.quarter_turns)
        return FingerState(state.d_left_m + dl, state.d_right_m + dr, (state.quarter_turns + dk) % 4)

    def roll_path(self, state: FingerState, ccw: bool, samples: int = roll.ROLL_SAMPLES) -> list[Configuration]:
        """Configurations along the roll, phi from 0 to 90 deg (the last one is the end state)."""
        phi = np.linspace(0.0, math.pi / 2.0, samples)
        sol = roll.roll_chain(self.hand, self.obj, ccw, state.d_left_m, state.d_right_m, state.quarter_turns, phi)
        end = self.roll_end(state, ccw)
        return [
            Configuration(
                state if i < samples - 1 else end,
                Mode.ROTATE,
                float(sol.theta_left[i]),
                float(sol.theta_right[i]),
                ObjectPose(float(sol.x[i]), float(sol.y[i]), float(sol.yaw[i])),
            )
            for i in range(samples)
        ]


def _describe(state: FingerState) -> str:
    return f"({state.d_left_m * 100:.2f} cm, {state.d_right_m * 100:.2f} cm, {state.alpha_deg:g} deg)"


def _configuration(sol: ChainArrays, state: FingerState, mode: Mode) -> Configuration:
    return Configuration(
        state,
        mode,
        float(sol.theta_left),
        float(sol.theta_right),
        ObjectPose(float(sol.x), float(sol.y), float(sol.yaw)),
    )
