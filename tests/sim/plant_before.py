"""The plant's period and the hand's encoder readings as they were before the constructor-built states (2026-12-17).

``PlantBefore`` is :class:`vfopt.sim.plant.Plant` with the old ``step``, ``_motor_command``, ``_move``, ``_slide``
and ``_apply``: every new state made by ``dataclasses.replace``, one field change at a time; ``observe_before`` is
the old ``SimHand._observe`` (numpy arrays for the two encoders). tests/sim/test_sim_plant.py runs seeded episodes
on both and compares them to the bit. Not used by the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vfopt.backends import SQUEEZE_CURRENT_A, Command, Drive, Fault, Finger, Observation, friction_mode
from vfopt.model.state import Mode
from vfopt.sim.chain import Driven, drive_slide
from vfopt.sim.plant import GRIP_FACTOR_MAX, GRIP_FACTOR_MIN, Motor, Plant, PlantState, _quantize


@dataclass(frozen=True, slots=True)
class PlantBefore(Plant):
    def step(self, ps: PlantState, command: Command, dt: float, rng: np.random.Generator) -> PlantState:
        ps = self._command_friction(ps, command, rng)
        if ps.friction != ps.commanded and ps.t_s >= ps.physical_at_s - 1e-12:
            ps = self._friction_changes(ps, rng)
        if ps.reported != ps.commanded and ps.t_s >= ps.report_at_s - 1e-12:
            ps = replace(ps, reported=ps.commanded)
        ps = replace(ps, left=self._motor_command(ps, Finger.LEFT, command, rng))
        ps = replace(ps, right=self._motor_command(ps, Finger.RIGHT, command, rng))
        if ps.fault is None:
            ps = self._move(ps, dt, rng)
        return replace(ps, t_s=ps.t_s + dt)

    def _motor_command(self, ps: PlantState, which: Finger, command: Command, rng: np.random.Generator) -> Motor:
        motor = ps.motor(which)
        fc = command.finger(which)
        if fc.drive is not Drive.POSITION:
            return replace(motor, drive=fc.drive, command_rad=math.nan, target_rad=math.nan, clamped=False,
                           blocked=False, velocity_rad_s=0.0 if fc.drive is Drive.HOLD else motor.velocity_rad_s,
                           current_a=fc.current_a)
        if motor.drive is Drive.POSITION and fc.target_rad == motor.command_rad:
            return replace(motor, current_a=fc.current_a)
        faults = self.faults
        goal = _quantize(fc.target_rad, faults.quantum_rad) - ps.encoder_offset(which)
        gain = 1.0 + faults.step_scale_std * float(rng.standard_normal()) if faults.step_scale_std > 0 else 1.0
        target = motor.theta_rad + gain * (goal - motor.theta_rad)
        if faults.position_noise_rad > 0:
            target += faults.position_noise_rad * float(rng.standard_normal())
        grip = motor.grip if motor.drive is Drive.POSITION else 1.0
        if faults.grip_std > 0 and motor.drive is not Drive.POSITION:
            grip = min(max(1.0 + faults.grip_std * float(rng.standard_normal()), GRIP_FACTOR_MIN), GRIP_FACTOR_MAX)
        limits = self.model.hand.left_range if which is Finger.LEFT else self.model.hand.right_range
        clamped = not (limits.min_rad <= goal <= limits.max_rad)
        target = min(max(target, limits.min_rad), limits.max_rad)
        return replace(
            motor, drive=Drive.POSITION, command_rad=fc.target_rad, target_rad=target, clamped=clamped,
            blocked=False, current_a=fc.current_a, grip=grip,
        )

    def _move(self, ps: PlantState, dt: float, rng: np.random.Generator) -> PlantState:
        drivers = [f for f in Finger if ps.motor(f).drive is Drive.POSITION]
        if not drivers:
            return ps
        if len(drivers) == 2:
            return replace(ps, left=_blocked(ps.left), right=_blocked(ps.right))
        driver = drivers[0]
        motor = ps.motor(driver)
        squeezer = ps.motor(driver.other)
        if squeezer.drive is not Drive.SQUEEZE or motor.current_a <= squeezer.current_a:
            return _set(ps, driver, _blocked(motor))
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

    def _slide(self, ps: PlantState, driver: Finger, theta: float, velocity: float,
               rng: np.random.Generator) -> PlantState:
        hand, obj = self.model.hand, self.model.obj
        mode = ps.seat
        solved = drive_slide(hand, obj, mode, ps.state, driver, theta)
        if solved is None:
            return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), Fault.OBJECT_LOST,
                               "no closed chain: the object no longer touches the sliding finger")
        if self.faults.slip_bias != 0.0 or self.faults.slip_std > 0.0:
            solved = self._creep(ps, solved, driver, theta, rng)  # the creep's model is not what this file compares
        problem = self._check(solved, driver)
        if problem is not None:
            fault, message = problem
            return self._fault(_set(ps, driver, _blocked(ps.motor(driver))), fault, message)
        return self._apply(ps, solved, driver, velocity)

    def _apply(self, ps: PlantState, solved: Driven, driver: Finger, velocity: float) -> PlantState:
        left = replace(ps.left, theta_rad=solved.theta_left_rad)
        right = replace(ps.right, theta_rad=solved.theta_right_rad)
        if driver is Finger.LEFT:
            left = replace(left, velocity_rad_s=velocity, blocked=False)
        else:
            right = replace(right, velocity_rad_s=velocity, blocked=False)
        return replace(ps, left=left, right=right, pose=solved.pose, state=solved.state)


def _blocked(motor: Motor) -> Motor:
    return replace(motor, velocity_rad_s=0.0, blocked=True)


def _set(ps: PlantState, which: Finger, motor: Motor) -> PlantState:
    return replace(ps, left=motor) if which is Finger.LEFT else replace(ps, right=motor)


def observe_before(self: Any, state: PlantState, capture: bool) -> Observation:
    """``SimHand._observe`` as it was."""
    faults = self.plant.faults
    noise = faults.encoder_noise_rad
    readings = np.array([state.left.theta_rad + state.encoder_offset(Finger.LEFT),
                         state.right.theta_rad + state.encoder_offset(Finger.RIGHT)])
    if noise > 0:
        readings = readings + noise * self._rng.standard_normal(2)
    if faults.quantum_rad > 0:
        readings = np.round(readings / faults.quantum_rad) * faults.quantum_rad
    frame, frame_t = (None, None)
    if capture and self._camera is not None:
        frame, frame_t = self._camera.frame(state.t_s)
    return Observation(
        t_s=state.t_s, theta_left_rad=float(readings[0]), theta_right_rad=float(readings[1]),
        friction_left=state.reported[0], friction_right=state.reported[1], moving_left=state.left.moving,
        moving_right=state.right.moving, frame=frame, frame_t_s=frame_t, fault=state.fault, message=state.message,
    )
