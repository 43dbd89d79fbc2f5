"""The simulated plant: the closed chain of the TRUE hand and object, driven by motor commands.

Quasi-static: at every step the object is where the closed chain puts it for the finger
angles (no dynamics beyond the motors' speed and acceleration limits). What moves is
decided by the friction in force and the motor drives (REFERENCE.md sections 3-4, 7):

===============  ==========================================================================
friction         what a position-driven finger does (the other one squeezing)
===============  ==========================================================================
{high, low}      the object, flush on the left pad at fixed d_L, slides along the right
                 finger: :func:`vfopt.sim.chain.drive_slide` gives the follower's angle
                 and d_R. Slip: d_L creeps in the slide's direction.
{low, high}      the mirror image: flush on the right pad, sliding along the left finger.
{high, high}     opening the right finger rolls the object CCW if it is flush on the left
                 pad, opening the left rolls it CW if flush on the right pad
                 (:func:`vfopt.sim.chain.roll_table`); at 90 deg the roll completes and the
                 object is wedged: the driver is blocked until the friction changes.
                 Any other drive is blocked.
===============  ==========================================================================

A finger is blocked (it stops where it is) when the drives do not make a motion: no
squeezing partner, both fingers position-driven, a roll that does not apply, or a
position finger whose current limit does not exceed the partner's squeeze. A blocked
finger is not a fault; the controller sees it stop short of its target.

The squeeze current is the grip: slip scales with the nominal squeeze
(``backends.SQUEEZE_CURRENT_A``) over the effective one (the commanded current, times
the move's grip factor and the lever-arm factor of ``Faults.grip_std`` and
``grip_lever``), and a grip below ``Faults.grip_min`` of nominal drops the object (a
fault) when the other finger moves.

When the sticking pad changes (a {high, low} <-> {low, high} change, through {high,
high}), the object re-seats flush on the new sticking pad at the same finger state
(d_L, d_R), as the model assumes, moved by ``Faults.reseat_std_m`` noise; the fingers
jump to that chain's angles. The motors servo on their encoders, whose calibration
offsets (``Faults.encoder_*``, :meth:`PlantState.encoder_offset`) shift every position
target away from the true angle the controller meant. A roll left
unfinished when the friction changes completes if it got past 45 deg and falls back
otherwise.

Faults end motion for good: a finger reaching its joint limit (the position finger
commanded beyond it, or the follower needing to go beyond it), the object reaching the
end of a finger's travel, or no closed chain (the object would drop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vfopt.backends import (
    HOLD_CURRENT_A,
    SQUEEZE_CURRENT_A,
    Command,
    Drive,
    Fault,
    Finger,
    check_friction_change,
    friction_mode,
)
from vfopt.model import KinematicModel
from vfopt.model.limits import MotionLimits
from vfopt.model.state import FingerState, Friction, Mode, ObjectPose
from vfopt.sim.chain import Driven, RollTable, drive_slide, roll_pose, roll_table
from vfopt.sim.faults import GRIP_REFERENCE_D_M, Faults

ARRIVED_RAD = 1e-9
"""A motor this close to its target has arrived."""
GRIP_FACTOR_MIN, GRIP_FACTOR_MAX = 0.05, 3.0
"""Bounds of a move's grip factor g (``Faults.grip_std``): a normal draw, clipped."""
CREEP_SOLVE_FLOOR = 0.25
"""The least 1 - kappa J of a step's creep (:meth:`Plant._creep`): a step slides at most four times
what it would without slip (kappa J near 1 has no consistent creep)."""
TRAVEL_SLACK_M = 0.005
"""How far the real pads reach beyond the model's finger travel (6.5 to 13 cm): the object
reaches the end of a finger, a fault, only this far outside it."""


@dataclass(frozen=True, slots=True)
class Motor:
    """One finger motor: its true angle and velocity, and the move it is making."""

    theta_rad: float
    velocity_rad_s: float = 0.0
    drive: Drive = Drive.HOLD
    command_rad: float = math.nan  # the last commanded position target
    target_rad: float = math.nan  # where this move really goes (noise, short/overshoot, joint limit)
    clamped: bool = False  # the commanded target was beyond the joint limit: stopped there
    blocked: bool = False
    current_a: float = HOLD_CURRENT_A  # the squeeze current, or the current limit of a position move
    grip: float = 1.0  # a position move's grip factor g (Faults.grip_std): the other finger's squeeze, relative

    @property
    def moving(self) -> bool:
        return self.velocity_rad_s != 0.0 and not self.blocked


@dataclass(frozen=True, slots=True, eq=False)
class PlantState:
    """Everything the plant knows at time ``t_s``, in the true geometry.

    ``seat`` is the chain the object sits in: SLIDE_RIGHT when flush on the left pad,
    SLIDE_LEFT when flush on the right pad.
    """

    t_s: float
    state: FingerState
    seat: Mode
    left: Motor
    right: Motor
    pose: ObjectPose
    friction: tuple[Friction, Friction]
    commanded: tuple[Friction, Friction]
    reported: tuple[Friction, Friction]
    report_at_s: float
    physical_at_s: float
    roll: RollTable | None = None
    roll_phi: float = 0.0
    rolled: bool = False
    fault: Fault | None = None
    message: str = ""
    encoder_offset_rad: tuple[float, float] = (0.0, 0.0)
    encoder_drift_rad_s: tuple[float, float] = (0.0, 0.0)

    def motor(self, which: Finger) -> Motor:
        return self.left if which is Finger.LEFT else self.right

    def encoder_offset(self, which: Finger) -> float:
        """What the encoder of ``which`` reads minus its true angle, now (``Faults.encoder_*``)."""
        i = 0 if which is Finger.LEFT else 1
        return self.encoder_offset_rad[i] + self.encoder_drift_rad_s[i] * self.t_s


@dataclass(frozen=True, slots=True)
class Plant:
    """The true hand and object, how fast they move, and what goes wrong.

    ``travel_slack_m``: see :data:`TRAVEL_SLACK_M`.
    """

    model: KinematicModel
    limits: MotionLimits
    faults: Faults
    travel_slack_m: float = TRAVEL_SLACK_M

    # -- start -----------------------------------------------------------------------
    def initial(self, start: FingerState) -> PlantState:
        """The object at ``start`` (a finger state of the true model), both surfaces high.

        It sits flush on the left pad (slide-on-right chain) if that chain is feasible
        there, else on the right pad. Raises :class:`InfeasibleStateError` if neither is.
        """
        seat = Mode.SLIDE_RIGHT if self.model.is_feasible(start, Mode.SLIDE_RIGHT) else Mode.SLIDE_LEFT
        config = self.model.configuration(start, seat)
        high = (Friction.HIGH, Friction.HIGH)
        return PlantState(
            t_s=0.0,
            state=start,
            seat=seat,
            left=Motor(config.theta_left_rad),
            right=Motor(config.theta_right_rad),
            pose=config.object,
            friction=high,
            commanded=high,
            reported=high,
            report_at_s=0.0,
            physical_at_s=0.0,
        )

    def calibrate(self, ps: PlantState, rng: np.random.Generator) -> PlantState:
        """``ps`` with this run's encoder calibration errors drawn from ``rng`` (none without them)."""
        faults = self.faults
        if faults.encoder_offset_std_rad == 0.0 and faults.encoder_drift_std_rad_s == 0.0:
            return ps
        offset = rng.normal(0.0, 1.0, 2) * faults.encoder_offset_std_rad
        drift = rng.normal(0.0, 1.0, 2) * faults.encoder_drift_std_rad_s
        return replace(ps, encoder_offset_rad=(float(offset[0]), float(offset[1])),
                       encoder_drift_rad_s=(float(drift[0]), float(drift[1])))

    # -- one step --------------------------------------------------------------------
    def step(self, ps: PlantState, command: Command, dt: float, rng: np.random.Generator) -> PlantState:
        """Apply ``command`` for ``dt`` seconds (one integration step)."""
        ps = self._command_friction(ps, command, rng)
        if ps.friction != ps.commanded and ps.t_s >= ps.physical_at_s - 1e-12:
            ps = self._friction_changes(ps, rng)
        reported = ps.reported
        if reported != ps.commanded and ps.t_s >= ps.report_at_s - 1e-12:
            reported = ps.commanded
        left = self._motor_command(ps, Finger.LEFT, command, rng)  # each motor's command reads only its own
        right = self._motor_command(ps, Finger.RIGHT, command, rng)
        if ps.fault is None and (left.drive is Drive.POSITION or right.drive is Drive.POSITION):
            ps = self._move(_evolved(ps, left=left, right=right, reported=reported), dt, rng)
            return _evolved(ps, t_s=ps.t_s + dt)
        return _evolved(ps, left=left, right=right, reported=reported, t_s=ps.t_s + dt)  # nothing to move

    def _command_friction(self, ps: PlantState, command: Command, rng: np.random.Generator) -> PlantState:
        if command.friction == ps.commanded:
            return ps
        check_friction_change(ps.commanded, command.friction)
        nominal = self.limits.friction_switch_s
        extra = self.faults.switch_delay_s
        if self.faults.switch_jitter_s > 0:
            extra += float(rng.uniform(0.0, self.faults.switch_jitter_s))
        return replace(
            ps, commanded=command.friction, report_at_s=ps.t_s + nominal,
            physical_at_s=ps.t_s + max(0.0, nominal + extra),
        )

    def _friction_changes(self, ps: PlantState, rng: np.random.Generator) -> PlantState:
        new = ps.commanded
        mode = friction_mode(new)
        if ps.roll is not None and mode is not Mode.ROTATE:
            ps = self._finish_roll(ps, rng, complete=ps.roll_phi >= math.pi / 4)
        ps = replace(ps, friction=new, rolled=False)
        if mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT) and ps.seat is not mode:
            assert mode is not None
            landed = ps.state
            sol = self.model.chain(landed, mode)
            std = self.faults.reseat_std_m
            if std > 0:
                shift = rng.normal(0.0, std, 2)
                s = ps.state
                moved = FingerState(s.d_left_m + float(shift[0]), s.d_right_m + float(shift[1]), s.quarter_turns)
                noisy = self.model.chain(moved, mode)
                if bool(noisy.closes):  # else it lands where the model says
                    landed, sol = moved, noisy
            if not bool(sol.closes):
                return self._fault(ps, Fault.OBJECT_LOST,
                                   "the object cannot sit flush on the other pad: the chain does not close")
            seated = Driven(float(sol.theta_left), float(sol.theta_right), landed,
                            ObjectPose(float(sol.x), float(sol.y), float(sol.yaw)))
            problem = self._check(seated, Finger.LEFT, both=True)
            if problem is not None:
                return self._fault(ps, problem[0], f"the object cannot sit flush on the other pad: {problem[1]}")
            ps = replace(
                ps,
                seat=mode,
                state=landed,
                left=_moved(ps.left, seated.theta_left_rad),
                right=_moved(ps.right, seated.theta_right_rad),
                pose=seated.pose,
            )
        return ps

    def _motor_command(self, ps: PlantState, which: Finger, command: Command, rng: np.random.Generator) -> Motor:
        motor = ps.motor(which)
        fc = command.finger(which)
        if fc.drive is not Drive.POSITION:
            velocity = 0.0 if fc.drive is Drive.HOLD else motor.velocity_rad_s
            if (motor.drive is fc.drive and not motor.clamped and not motor.blocked and motor.current_a == fc.current_a
                    and math.isnan(motor.command_rad) and math.isnan(motor.target_rad)
                    and _same_float(motor.velocity_rad_s, velocity)):
                return motor  # held or squeezing as it was: the same values
            return Motor(motor.theta_rad, velocity, fc.drive, math.nan, math.nan, False, False, fc.current_a,
                         motor.grip)
        if motor.drive is Drive.POSITION and fc.target_rad == motor.command_rad:
            return motor if motor.current_a == fc.current_a else replace(motor, current_a=fc.current_a)
        faults = self.faults
        # the motor servos on its own encoder: its target, in true angles, is off by the encoder's offset
        goal = _quantize(fc.target_rad, faults.quantum_rad) - ps.encoder_offset(which)
        gain = 1.0 + faults.step_scale_std * float(rng.standard_normal()) if faults.step_scale_std > 0 else 1.0
        target = motor.theta_rad + gain * (goal - motor.theta_rad)
        if faults.position_noise_rad > 0:
            target += faults.position_noise_rad * float(rng.standard_normal())
        grip = motor.grip if motor.drive is Drive.POSITION else 1.0  # one grip per move, kept when retargeted
        if faults.grip_std > 0 and motor.drive is not Drive.POSITION:
            grip = min(max(1.0 + faults.grip_std * float(rng.standard_normal()), GRIP_FACTOR_MIN), GRIP_FACTOR_MAX)
        # A goal beyond the joint limit stops the finger there (a fault); a goal within it that
        # the move overshoots is stopped at the limit by the motor (no fault).
        limits = self.model.hand.left_range if which is Finger.LEFT else self.model.hand.right_range
        clamped = not (limits.min_rad <= goal <= limits.max_rad)
        target = min(max(target, limits.min_rad), limits.max_rad)
        return replace(
            motor, drive=Drive.POSITION, command_rad=fc.target_rad, target_rad=target, clamped=clamped,
            blocked=False, current_a=fc.current_a, grip=grip,
        )

    # -- motion ----------------------------------------------------------------------
    def _move(self, ps: PlantState, dt: float, rng: np.random.Generator) -> PlantState:
        left_drives, right_drives = ps.left.drive is Drive.POSITION, ps.right.drive is Drive.POSITION
        if not (left_drives or right_drives):
            return ps
        if left_drives and right_drives:
            return replace(ps, left=_blocked(ps.left), right=_blocked(ps.right))
        driver = Finger.LEFT if left_drives else Finger.RIGHT
        motor = ps.motor(driver)
        squeezer = ps.motor(driver.other)
        if squeezer.drive is not Drive.SQUEEZE or motor.current_a <= squeezer.current_a:
            return _set(ps, driver, _blocked(motor))  # nothing to move against, or the squeeze wins
        if self._squeeze(ps, driver) < self.faults.grip_min * SQUEEZE_CURRENT_A:
            return self._fault(_set(ps, driver, _blocked(motor)), Fault.OBJECT_LOST, (
                f"the {driver.other.value} finger squeezes with {squeezer.current_a:.3f} A, too weak to hold "
                f"the object (a grip of at least {self.faults.grip_min:g} of nominal, found "
                f"{self._squeeze(ps, driver) / SQUEEZE_CURRENT_A:.2f})"))
        theta, velocity, arrived = self._profile(motor, dt)
        if theta == motor.theta_rad:
            ps = _set(ps, driver, replace(motor, velocity_rad_s=0.0))
            return self._limit_fault(ps, driver) if arrived else ps
        mode = friction_mode(ps.friction)
        if mode is Mode.ROTATE:
            ps = self._roll(ps, driver, theta, velocity, rng)
        else:
            ps = self._slide(ps, driver, theta, velocity, rng)
        if arrived and ps.fault is None and not ps.motor(driver).blocked:
            ps = _set(ps, driver, replace(ps.motor(driver), velocity_rad_s=0.0))
            ps = self._limit_fault(ps, driver)
        return ps

    def _squeeze(self, ps: PlantState, driver: Finger) -> float:
        """The squeeze current that would give the grasp's normal force at the reference lever arm.

        g I (d_0 / d)^lambda (``Faults.grip_std``, ``grip_lever``): the commanded current I of
        the squeezing finger, the move's grip factor g, its contact at distance d.
        """
        current = ps.motor(driver.other).current_a * ps.motor(driver).grip
        lever = self.faults.grip_lever
        if lever > 0:
            d = ps.state.d_left_m if driver.other is Finger.LEFT else ps.state.d_right_m
            current *= (GRIP_REFERENCE_D_M / max(d, 1e-3)) ** lever
        return current

    def _profile(self, motor: Motor, dt: float) -> tuple[float, float, bool]:
        """The motor's next angle and velocity toward its target (speed and acceleration limited)."""
        remaining = motor.target_rad - motor.theta_rad
        if abs(remaining) <= ARRIVED_RAD:
            return motor.target_rad, 0.0, True
        accel = self.limits.max_finger_accel_rad_s2
        speed = self.limits.max_finger_speed_rad_s
        wanted = math.copysign(min(speed, math.sqrt(2.0 * accel * abs(remaining))), remaining)
        velocity = motor.velocity_rad_s + min(max(wanted - motor.velocity_rad_s, -accel * dt), accel * dt)
        if velocity * remaining <= 0.0:  # starting from rest toward the target
            velocity = math.copysign(min(accel * dt, abs(wanted)), remaining)
        step = velocity * dt
        if abs(step) >= abs(remaining):
            return motor.target_rad, 0.0, True
        return motor.theta_rad + step, velocity, False

    def _limit_fault(self, ps: PlantState, driver: Finger) -> PlantState:
        motor = ps.motor(driver)
        if not motor.clamped:
            return ps
        return self._fault(
            ps, Fault.JOINT_LIMIT,
            f"the {driver.value} finger stopped at its joint limit {math.degrees(motor.target_rad):.1f} deg",
        )

    def _slide(self, ps: PlantState, driver: Finger, theta: float, velocity: float,
               rng: np.random.Generator) -> PlantState:
        hand, obj = self.model.hand, self.model.obj
        mode = ps.seat
        solved = drive_slide(hand, obj, mode, ps.state, driver, theta)
        if solved is None:
            return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), Fault.OBJECT_LOST,
                               "no closed chain: the object no longer touches the sliding finger")
        if self.faults.slip_bias != 0.0 or self.faults.slip_std > 0.0:
            solved = self._creep(ps, solved, driver, theta, rng)
        problem = self._check(solved, driver)
        if problem is not None:
            fault, message = problem
            return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), fault, message)
        return self._apply(ps, solved, driver, velocity)

    def _creep(self, ps: PlantState, solved: Driven, driver: Finger, theta: float,
               rng: np.random.Generator) -> Driven:
        """``solved`` (the step's slide without slip) with the sticking contact crept.

        The creep c is kappa = slip_bias N_0 / N (``Faults.slip_*``, :meth:`_squeeze`) times
        the slide s the sliding contact really makes, plus noise sigma = slip_std N(0, 1)
        N_0 / N times the slide m it would make without slip. With the driver at ``theta``,
        moving the sticking contact by c moves the sliding one too, by J c (J = ds / dc
        along the chain, about +1 where the fingers are near parallel): s = m + J c, so

        .. math:: c = \\kappa s + \\sigma m = \\frac{(\\kappa + \\sigma) \\, m}{1 - \\kappa J},

        with J from a first solve at c_0 = kappa m and 1 - kappa J at least
        :data:`CREEP_SOLVE_FLOOR`. A move's creep per unit of slide is kappa, its noise
        averaging out over the steps (noise on s would bias it by Var(sigma) J / (1 -
        kappa J)). Sized on m alone, it was kappa / (1 + kappa J) instead: -1.41 on a slide
        whose creep per unit of m was -0.58, J 1.02 (Table II task 3).
        """
        faults, mode = self.faults, ps.seat
        hand, obj = self.model.hand, self.model.obj
        sliding = (lambda s: s.d_right_m) if mode is Mode.SLIDE_RIGHT else (lambda s: s.d_left_m)
        moved = sliding(solved.state) - sliding(ps.state)
        # the sticking contact holds by friction, proportional to the squeeze (the normal force)
        weakness = SQUEEZE_CURRENT_A / max(self._squeeze(ps, driver), 1e-9)
        noise = faults.slip_std * float(rng.standard_normal()) * weakness
        kappa = faults.slip_bias * weakness
        if moved == 0.0 or kappa + noise == 0.0:
            return solved
        gain = 0.0  # J
        if kappa != 0.0:
            once = drive_slide(hand, obj, mode, _crept(solved.state, mode, kappa * moved), driver, theta)
            if once is None:
                return solved
            gain = (sliding(once.state) - sliding(solved.state)) / (kappa * moved)
        creep = (kappa + noise) * moved / max(1.0 - kappa * gain, CREEP_SOLVE_FLOOR)
        again = drive_slide(hand, obj, mode, _crept(solved.state, mode, creep), driver, theta)
        return solved if again is None else again

    def _roll(self, ps: PlantState, driver: Finger, theta: float, velocity: float,
              rng: np.random.Generator) -> PlantState:
        ccw = driver is Finger.RIGHT
        seat_ok = ps.seat is (Mode.SLIDE_RIGHT if ccw else Mode.SLIDE_LEFT)
        if ps.rolled or not seat_ok or (ps.roll is not None and ps.roll.ccw != ccw):
            return _set(ps, driver, _blocked(ps.motor(driver)))
        hand, obj = self.model.hand, self.model.obj
        table = ps.roll
        if table is None:
            table = roll_table(hand, obj, ps.state, ccw)
            if table.usable < 2:
                fault = Fault.JOINT_LIMIT if table.blocked_by_limit else Fault.OBJECT_LOST
                return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), fault,
                                   f"a {'ccw' if ccw else 'cw'} roll cannot start at {_state_text(ps.state)}")
            ps = replace(ps, roll=table, roll_phi=0.0)
        end, begin = table.end_driver_rad, float(table.driver_angles()[0])
        if (theta > begin) if ccw else (theta < begin):  # closing back beyond the roll's start
            return _set(ps, driver, _blocked(ps.motor(driver)))
        past_end = (theta <= end) if ccw else (theta >= end)
        phi = table.phi_for(theta)
        config = roll_pose(hand, obj, table, phi)
        ps = replace(ps, roll_phi=phi)
        if not past_end:
            return self._apply(ps, config, driver, velocity)
        ps = self._apply(ps, config, driver, 0.0)
        if not table.complete:
            fault = Fault.JOINT_LIMIT if table.blocked_by_limit else Fault.OBJECT_LOST
            what = "a joint limit" if table.blocked_by_limit else "no closed chain"
            return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), fault,
                               f"the roll stopped at {math.degrees(phi):.0f} deg: {what}")
        ps = self._finish_roll(ps, rng, complete=True)
        return _set(replace(ps, rolled=True), driver, _blocked(ps.motor(driver)))

    def _finish_roll(self, ps: PlantState, rng: np.random.Generator, complete: bool) -> PlantState:
        table = ps.roll
        assert table is not None
        seat = Mode.SLIDE_RIGHT if table.ccw else Mode.SLIDE_LEFT
        if complete:
            end = self.model.roll_end(table.start, table.ccw)
            std = self.faults.roll_slip_std_m
            if std > 0:
                slip = rng.normal(0.0, std, 2)
                end = FingerState(end.d_left_m + float(slip[0]), end.d_right_m + float(slip[1]), end.quarter_turns)
            reference = roll_pose(self.model.hand, self.model.obj, table, math.pi / 2)
        else:
            end = table.start
            reference = roll_pose(self.model.hand, self.model.obj, table, 0.0)
        ps = replace(ps, roll=None, roll_phi=0.0, state=end, seat=seat)
        if self.model.is_feasible(end, seat):
            config = self.model.configuration(end, seat)
            return replace(ps, left=_moved(ps.left, config.theta_left_rad),
                           right=_moved(ps.right, config.theta_right_rad), pose=config.object)
        return replace(ps, left=_moved(ps.left, reference.theta_left_rad),
                       right=_moved(ps.right, reference.theta_right_rad), pose=reference.pose)

    def _check(self, solved: Driven, driver: Finger, both: bool = False) -> tuple[Fault, str] | None:
        """A joint limit of the follower (of both fingers with ``both``), or the end of a finger's travel."""
        hand = self.model.hand
        for finger in (Finger.LEFT, Finger.RIGHT) if both else (driver.other,):
            theta = solved.theta_left_rad if finger is Finger.LEFT else solved.theta_right_rad
            limits = hand.left_range if finger is Finger.LEFT else hand.right_range
            if not limits.min_rad <= theta <= limits.max_rad:
                bound = limits.min_rad if theta < limits.min_rad else limits.max_rad
                return Fault.JOINT_LIMIT, (
                    f"the {finger.value} finger, following the object, would go to {math.degrees(theta):.1f} deg, "
                    f"beyond its joint limit {math.degrees(bound):.1f} deg"
                )
        for name, d in (("left", solved.state.d_left_m), ("right", solved.state.d_right_m)):
            if not hand.travel_min_m - self.travel_slack_m <= d <= hand.travel_max_m + self.travel_slack_m:
                return Fault.TRAVEL_LIMIT, (
                    f"the object reached the end of the {name} finger's travel (d = {d * 100:.2f} cm, "
                    f"travel {hand.travel_min_m * 100:.1f} to {hand.travel_max_m * 100:.1f} cm)"
                )
        return None

    def _apply(self, ps: PlantState, solved: Driven, driver: Finger, velocity: float) -> PlantState:
        if driver is Finger.LEFT:
            left = _driven(ps.left, solved.theta_left_rad, velocity)
            right = _moved(ps.right, solved.theta_right_rad)
        else:
            left = _moved(ps.left, solved.theta_left_rad)
            right = _driven(ps.right, solved.theta_right_rad, velocity)
        return _evolved(ps, left=left, right=right, pose=solved.pose, state=solved.state)

    def _fault(self, ps: PlantState, fault: Fault, message: str) -> PlantState:
        return replace(
            ps, fault=fault, message=message, left=replace(ps.left, velocity_rad_s=0.0),
            right=replace(ps.right, velocity_rad_s=0.0),
        )


# The plant makes a few new states a period: these build them with the constructor, positionally, about
# twice as fast as dataclasses.replace (which looks up every field by name). Each takes every field of its
# class (tests/sim/test_sim_plant.py checks them against replace).

def _moved(motor: Motor, theta: float) -> Motor:
    """``motor`` at angle ``theta``: ``replace(motor, theta_rad=theta)``."""
    return Motor(theta, motor.velocity_rad_s, motor.drive, motor.command_rad, motor.target_rad, motor.clamped,
                 motor.blocked, motor.current_a, motor.grip)


def _driven(motor: Motor, theta: float, velocity: float) -> Motor:
    """``motor`` driven to ``theta`` at ``velocity``: ``replace(motor, theta_rad=theta, velocity_rad_s=velocity,
    blocked=False)``."""
    return Motor(theta, velocity, motor.drive, motor.command_rad, motor.target_rad, motor.clamped, False,
                 motor.current_a, motor.grip)


def _evolved(ps: PlantState, *, t_s: float | None = None, state: FingerState | None = None,
             left: Motor | None = None, right: Motor | None = None, pose: ObjectPose | None = None,
             reported: tuple[Friction, Friction] | None = None) -> PlantState:
    """``replace(ps, ...)`` for the fields a period changes (those given)."""
    return PlantState(
        ps.t_s if t_s is None else t_s, ps.state if state is None else state, ps.seat,
        ps.left if left is None else left, ps.right if right is None else right, ps.pose if pose is None else pose,
        ps.friction, ps.commanded, ps.reported if reported is None else reported, ps.report_at_s, ps.physical_at_s,
        ps.roll, ps.roll_phi, ps.rolled, ps.fault, ps.message, ps.encoder_offset_rad, ps.encoder_drift_rad_s,
    )


def _crept(state: FingerState, mode: Mode, creep: float) -> FingerState:
    """``state`` with the sticking contact of ``mode`` moved ``creep`` along its pad."""
    if mode is Mode.SLIDE_RIGHT:
        return FingerState(state.d_left_m + creep, state.d_right_m, state.quarter_turns)
    return FingerState(state.d_left_m, state.d_right_m + creep, state.quarter_turns)


def _same_float(a: float, b: float) -> bool:
    """Equal to the bit: 0.0 and -0.0 differ (a held motor's velocity is set to 0.0)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def _blocked(motor: Motor) -> Motor:
    return replace(motor, velocity_rad_s=0.0, blocked=True)


def _set(ps: PlantState, which: Finger, motor: Motor) -> PlantState:
    return replace(ps, left=motor) if which is Finger.LEFT else replace(ps, right=motor)


def _quantize(x: float, quantum: float) -> float:
    return round(x / quantum) * quantum if quantum > 0 else x


def _state_text(state: FingerState) -> str:
    return f"({state.d_left_m * 100:.2f} cm, {state.d_right_m * 100:.2f} cm, {state.alpha_deg:g} deg)"
