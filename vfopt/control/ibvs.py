r"""Image-based visual servoing on the object marker (paper section V-A).

Each iteration measures the marker's features s = (u_c, v_c, angle)
(:mod:`vfopt.vision.features`) in a frame exposed after the last move settled, and
computes the classic IBVS velocity reference

.. math::

    v_{ref} = -\lambda\, L^{+} e, \qquad e = s - s^{*},

with L the interaction matrix (:func:`vfopt.vision.features.interaction_matrix`) and s*
the features of the goal pose. The hand cannot follow v_ref (it is non-holonomic and turns
the object only in 90 deg rolls), so position and orientation are corrected separately:

- Position step: the measured position is inverted into the finger state on the chain
  the object sits on (:meth:`KinematicModel.state_from_position`, believed model). A
  finger state has one pose per sliding chain, and changing the sticking pad re-seats the
  object (it jumps by a few mm), so for each chain c the error is taken against the
  target's pose on c with the object where the re-seat would put it, giving v_c. Each
  chain's Jacobian J_c (:func:`vfopt.model.kinematics.object_jacobian`: centre velocity
  per rad of the sticking finger) predicts the slide's velocity, and the slide whose
  predicted velocity is closest to v_c wins (:func:`vfopt.control.slides.select_slide`). How far it goes: the
  paper's rule, as fast as v_ref asks along the slide, away from the target; the classic
  joint velocities [J_R J_L]^-1 v near it (``IbvsParams.near_m``) and for hybrid. The
  step theta_dot becomes a slide of the sliding contact by delta_d = theta_dot /
  (d theta / d d) and a relative target of the position finger.
- Orientation step: with a quarter-turn error, first move toward the extreme position
  where the roll fits (the leftmost for CCW, the rightmost for CW, in the gripper
  frame: :mod:`vfopt.control.orientation`), then roll (``IbvsParams.roll_at``: there,
  the paper's rule and the default, or as soon as the roll fits on the way).
- What the wrong model (Table II task 3) needs: re-seats only where the encoders plus
  the believed angle change (with a margin growing with it) keep the fingers inside their
  joint limits (:func:`vfopt.control.slides.chains_at`); a learnt correction of the re-seat jump
  (:func:`~vfopt.control.servo_state.learn_jump`); and, out of a dead end where the
  other chain is out of reach (or a stall), the order of slides that keeps every
  re-seat safe (:func:`~vfopt.control.recovery.route_motion`, followed to the target from
  then on), or else an escape along the current chain
  (:func:`~vfopt.control.recovery.escape_motion`).

``lambda`` is per iteration (each move aims to remove that fraction of the error). The
loop stops when the measured position is within the tolerance with the right label
(reached), at the iteration or time cap (not_reached), when the error has not improved
over the stall window (stalled; vfopt's servo first starts its approach to the goal, or
to a roll's staging position, afresh, up to ``IbvsParams.approach_restarts`` times), or
when the marker has been missing for too many frames or no frame came for too long
(lost_marker).

Where each part lives: the loop and the moves it offers, :mod:`vfopt.control.servo`; the
position law, :mod:`vfopt.control.law`; the slide selection, :mod:`vfopt.control.slides`;
the orientation strategy, :mod:`vfopt.control.orientation`; the recoveries,
:mod:`vfopt.control.recovery`. This module is the IBVS controller on top of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vfopt.control.adapt import ModelSwitch
from vfopt.control.base import ControlOutput, Feedback, Verdict
from vfopt.control.motion import MotionSettings
from vfopt.control.servo import Servo
from vfopt.control.servo_core import ServoCore
from vfopt.control.servo_params import ROLL_RULES, IbvsParams
from vfopt.control.servo_state import Decision, Measurement, ServoState
from vfopt.frozen import replace

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout

__all__ = ["ROLL_RULES", "Ibvs", "IbvsParams"]


@dataclass(frozen=True, slots=True)
class Ibvs:
    """Pure IBVS toward the problem's goal (build with :meth:`for_problem`).

    ``servo`` is on the believed model; with ``models`` (vfopt's servo) the servo moves onto
    the object size the frames show (:mod:`vfopt.control.adapt`), with None (the paper's)
    it stays on the believed one.
    """

    servo: Servo
    models: ModelSwitch | None = None
    name: str = "ibvs"

    @classmethod
    def for_problem(
        cls,
        problem: Problem,
        params: IbvsParams | None = None,
        camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        settings: MotionSettings | None = None,
    ) -> Ibvs:
        params = params or IbvsParams()
        if params.paper:
            return cls(Servo.for_problem(problem, params, camera, layout, settings))
        models = ModelSwitch(problem, params, camera=camera, layout=layout, settings=settings)
        return cls(models.servo_for(models.believed_width_m), models)

    @property
    def core(self) -> ServoCore:
        return self.servo.core

    def start(self, feedback: Feedback) -> ServoState:
        return self.servo.start(feedback)

    def step(self, state: ServoState, feedback: Feedback) -> ControlOutput[ServoState]:
        models = self.models
        if models is None:
            return self.servo.tick(state, feedback, lambda s, m: self._decide(self.servo, s, m))
        servo = models.servo_for(models.width_of(state))
        polled = servo.poll(state, feedback)
        if isinstance(polled, ControlOutput):
            return polled
        servo, polled, _ = models.follow(polled)
        return servo.act(self._decide(servo, polled.state, polled.measurement), polled)

    def _decide(self, servo: Servo, state: ServoState, m: Measurement) -> Decision:
        distance = servo.at_goal(m)
        if distance is not None:
            why = f"measured {distance * 100:.3f} cm from the goal after {state.iteration} iterations"
            return Decision.end(Verdict.REACHED, state, why)
        state, capped = servo.count(state)
        if capped is not None:
            return capped
        k_error = (servo.goal.state.quarter_turns - m.quarter_turns) % 4
        if k_error != 0:
            return _afresh(servo, state, lambda s: servo.fix_label(s, m, k_error))
        return _afresh(servo, state, lambda s: servo.finish(s, m) or servo.toward(s, m, servo.goal))


def _afresh(servo: Servo, state: ServoState, decide: Callable[[ServoState], Decision]) -> Decision:
    """``decide(state)``; where that ends the run stalled, vfopt's servo decides again on a fresh approach
    (:attr:`IbvsParams.approach_restarts` of them per run, counted in ``ServoState.goal_index``, which keys
    the law's stall window): a new stall window (``target_key``), out of its route."""
    decision = decide(state)
    p = servo.params
    if decision.verdict is not Verdict.STALLED or p.paper or state.goal_index >= p.approach_restarts:
        return decision
    return decide(replace(decision.state, goal_index=state.goal_index + 1, target_key=(), routed=None,
                          next_mode=None))
