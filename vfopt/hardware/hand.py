r"""The real VF hand as a :class:`~vfopt.backends.Hand`: two XM430 motors, two friction servos, a camera.

:class:`HardwareHand` drives the devices of :mod:`vfopt.hardware` from a
:class:`~vfopt.hardware.config.HandConfig`; an emulated hand is the same class over
emulated devices (:mod:`vfopt.hardware.emulator.rig`).

Opening (once; nothing is written to EEPROM afterwards, so nothing drops torque while an
object is held): ping both motors and check their model numbers, torque off, Operating
Mode 5 (current-based position) and the Current Limit where they differ, the Indirect
Addresses of the per-period blocks (:mod:`vfopt.hardware.dynamixel`), goal := present
position at the hold current, torque on, the Bus Watchdog armed (``watchdog_ms``: a host
that dies stops the motors); then the friction link (both surfaces high) and the camera.

Each :meth:`~HardwareHand.step` writes once, waits on the clock until ``duration_s``
has passed since the previous step (sending the goals again every half Bus Watchdog
period of a longer wait, :class:`KeepAliveClock`), then reads once: a friction change if the command has
one (acknowledged; refused before anything is sent if it would drop the object), one Sync
Write of the motors' goals, the wait, one Sync Read of both motors' state, one friction
query, and the newest camera frame if one is asked for. A finger command becomes a goal
(REFERENCE.md section 7) as follows, with :math:`n(\theta)` the finger's calibration:

========  =====================================================================  ================
drive     goal position                                                          goal current
========  =====================================================================  ================
POSITION  :math:`n(\theta^*)`, the target clamped to the joint range              ``current_a``
SQUEEZE   :math:`n(\theta \mp 20^\circ)`: beyond contact, toward the other finger  ``current_a``
HOLD      the present position when the hold began                                ``current_a``
========  =====================================================================  ================

The profile velocity is the command's speed (or ``profile_speed_rad_s``) turned into
motor units through the calibration's slope. The squeeze finger's goal lies beyond the
object, so the current limit, not the goal, sets how hard it presses; the position
finger's higher current limit lets it lead the closed chain.

Faults, in the observation (the run loop ends on them): a hardware-error bit of a motor
(overload, overheating, ...) is :attr:`Fault.OVERLOAD`; a device that does not answer after
bounded retries (motors, friction servos), a port that vanishes, a tripped Bus Watchdog or
a camera without a new frame for ``camera_timeout_s`` is :attr:`Fault.COMMUNICATION`,
its message naming the device and port; a position target beyond the joint range stops
the finger at the limit, :attr:`Fault.JOINT_LIMIT` when it gets there. After a
communication or overload fault the hand makes itself safe at once (both surfaces high,
both motors holding where they are, torque off only on a motor whose hardware error
makes holding impossible) and answers later steps without touching the devices.

On :meth:`close`, on any exception leaving the ``with`` block, and on SIGINT or SIGTERM
(turned into :class:`Interrupted` while the hand is open in the main thread) the hand is
left safe the same way, the watchdog is disarmed and the ports are closed.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import FrameType, TracebackType
from typing import TYPE_CHECKING, Any

from vfopt.backends import (
    SAFE_FRICTION,
    Command,
    Drive,
    Fault,
    Finger,
    FingerCommand,
    HandStateError,
    Observation,
    check_friction_change,
)
from vfopt.errors import CommunicationError, ConfigError, DeviceFaultError, VfoptError
from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.clock import Clock, MonotonicClock
from vfopt.model.state import Friction

if TYPE_CHECKING:
    from vfopt.hardware.camera import FrameSource
    from vfopt.hardware.config import HandConfig
    from vfopt.hardware.friction import FrictionLink

log = logging.getLogger(__name__)

SQUEEZE_MARGIN_RAD = math.radians(20.0)
"""How far beyond the present angle, toward the other finger, a squeezing finger's goal lies."""
CLOSING = {Finger.LEFT: -1.0, Finger.RIGHT: 1.0}
"""The sign of the angle change that closes each finger (the left opens as theta_L grows, the right as
theta_R shrinks)."""
JOINT_LIMIT_TOLERANCE_RAD = math.radians(1.0)
"""A finger clamped at its joint limit has reached it within this."""
CAMERA_TIMEOUT_S = 1.0
"""No new camera frame for this long (while frames are asked for) is a communication fault."""
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived while a :class:`HardwareHand` was open (the hand is made safe on the way out)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


class KeepAliveClock:
    """A :class:`Clock` whose :meth:`sleep` calls ``ping`` every ``every_s()`` seconds of it.

    The hand's waits, and its friction link's, sleep on it, so the motors hear from the
    host at least that often whoever is waiting.
    """

    def __init__(self, clock: Clock, every_s: Callable[[], float], ping: Callable[[], object]) -> None:
        self.clock = clock
        self.every_s = every_s
        self.ping = ping

    def now(self) -> float:
        return self.clock.now()

    def sleep(self, seconds: float) -> None:
        piece = self.every_s()
        while seconds > piece:
            self.clock.sleep(piece)
            seconds -= piece
            self.ping()
        if seconds > 0:
            self.clock.sleep(seconds)


@dataclass(frozen=True, slots=True)
class _Latched:
    fault: Fault
    message: str


class HardwareHand:
    """The hand of a :class:`HandConfig` as a :class:`~vfopt.backends.Hand` (see the module docstring).

    Parameters
    ----------
    config
        Ports, IDs, calibration, currents, joint limits, watchdog.
    clock
        Time of every wait and time stamp (default: the wall clock).
    camera
        Where frames come from (None: observations carry no frame).
    name
        The backend's name in results.
    retries
        Bounded retries of every motor instruction and friction command.
    latency_ms
        The motor adapter's latency timer (:class:`~vfopt.hardware.dynamixel.DynamixelBus`).
    friction_timeout_s
        How long each friction command waits for its acknowledgement (wall time).
    camera_timeout_s
        See :data:`CAMERA_TIMEOUT_S`.
    handle_signals
        Turn SIGINT/SIGTERM into :class:`Interrupted` while open (main thread only).
    """

    deterministic = False

    def __init__(self, config: HandConfig, *, clock: Clock | None = None, camera: FrameSource | None = None,
                 name: str = "hardware", retries: int = 3, latency_ms: float = 16.0,
                 friction_timeout_s: float = 0.1, camera_timeout_s: float = CAMERA_TIMEOUT_S,
                 handle_signals: bool = True) -> None:
        self.config = config
        self.clock: Clock = clock or MonotonicClock()
        self.keep_alive = KeepAliveClock(self.clock, self._ping_every_s, self._ping)
        """The clock every wait of the hand (and of its friction link) sleeps on: it feeds the motors' watchdog."""
        self.camera = camera
        self.name = name
        self.retries = retries
        self.latency_ms = latency_ms
        self.friction_timeout_s = friction_timeout_s
        self.camera_timeout_s = camera_timeout_s
        self.handle_signals = handle_signals
        self._bus: dxl.DynamixelBus | None = None
        self._link: FrictionLink | None = None
        self._camera_open = False
        self._motors_ready = False
        self._open = False
        self._reset = False
        self._previous_handlers: dict[int, Any] = {}
        self._fault: _Latched | None = None
        self._t0 = 0.0
        self._last_t = 0.0
        self._state: dict[Finger, dxl.MotorState] = {}
        self._goals: dict[int, dxl.Goal] = {}
        self._hold: dict[Finger, int | None] = {Finger.LEFT: None, Finger.RIGHT: None}
        self._clamped: dict[Finger, float | None] = {Finger.LEFT: None, Finger.RIGHT: None}
        self._current_limit_units = dxl.current_units(config.current_limit_a)
        self._velocity_limit_units: dict[Finger, int] = {}
        self._frame_t: float | None = None  # capture time (clock) of the last frame delivered
        self._waiting_since: float | None = None  # frames asked for and none new since then
        self._frames = 0

    # -- context ---------------------------------------------------------------------
    def open(self) -> None:
        """Open and set up the devices (module docstring); does nothing if already open."""
        if self._open:
            return
        from vfopt.hardware import available

        why_not = available()
        if why_not is not None:
            raise ConfigError(f"the hardware backend cannot run: {why_not}", key="backend")
        from vfopt.hardware.friction import FrictionLink

        cfg = self.config
        names = {cfg.left.id: f"left motor (ID {cfg.left.id})", cfg.right.id: f"right motor (ID {cfg.right.id})"}
        self._bus = dxl.DynamixelBus(cfg.motor_port, cfg.motor_baud, retries=self.retries,
                                     latency_ms=self.latency_ms, names=names)
        self._link = FrictionLink(cfg.friction_port, baud=cfg.friction_baud, clock=self.keep_alive,
                                  switch_s=cfg.friction_switch_s, timeout_s=self.friction_timeout_s,
                                  retries=self.retries)
        self._motors_ready = False
        try:
            self._bus.open()
            self._set_up_motors()
            self._motors_ready = True
            self._link.open()
            if self.camera is not None:
                self.camera.open()
                self._camera_open = True
        except BaseException:
            self._close_devices(safe=self._motors_ready)
            raise
        self._fault = None
        self._open = True
        self._install_signals()

    def close(self) -> None:
        """Leave the hand safe (module docstring) and close the devices; idempotent."""
        if not self._open:
            return
        self._open = False
        self._reset = False
        try:
            self._close_devices(safe=True)
        finally:
            self._restore_signals()

    def __enter__(self) -> HardwareHand:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- episode ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        """Both surfaces high, both fingers holding where they are, the clock at 0.

        ``seed`` is accepted for the protocol; a real hand has nothing to seed.
        """
        if not self._open:
            raise HandStateError(f"the {self.name} hand is not open: use it as a context manager or call open()")
        link = self._require_link()
        self._fault = None
        if link.commanded != SAFE_FRICTION:
            link.set(*SAFE_FRICTION)
        link.wait_in_force()
        self._read()
        self._hold = {f: None for f in Finger}
        self._clamped = {f: None for f in Finger}
        tripped = [s.ident for s in self._state.values() if s.watchdog_tripped]
        for ident in tripped:  # silent since open (planning, say): the motor stopped where it was; clear it
            log.info("motor ID %d: clearing a tripped bus watchdog", ident)
            self.bus.write(ident, dxl.BUS_WATCHDOG, 0)
        self._write({f: FingerCommand.hold() for f in Finger})
        for ident in tripped:
            self.bus.write(ident, dxl.BUS_WATCHDOG, self._watchdog_units())
        if tripped:
            self._read()
        self._t0 = self._last_t = self.clock.now()
        self._frame_t = None
        self._waiting_since = None
        self._reset = True
        return self._observe(capture=True)

    def step(self, command: Command, duration_s: float) -> Observation:
        if not (self._open and self._reset):
            raise HandStateError(f"the {self.name} hand is not open and reset: call reset() first")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ConfigError(f"expected a step duration > 0 s, found {duration_s!r}", key="duration_s")
        link = self._require_link()
        check_friction_change(link.commanded, command.friction)
        if self._fault is not None:
            self._wait(duration_s)
            return self._faulted()
        try:
            if command.friction != link.commanded:
                link.set(*command.friction)
            self._write({Finger.LEFT: command.left, Finger.RIGHT: command.right})
            self._wait(duration_s)
            self._read()
            link.query()
            return self._observe(capture=command.capture)
        except (CommunicationError, DeviceFaultError) as exc:  # an error number in a reply: a refused instruction
            return self._latch(Fault.COMMUNICATION, str(exc))

    # -- counters --------------------------------------------------------------------
    def counters(self) -> Mapping[str, int]:
        """Traffic of the run so far: motor bus packets, friction packets, retries, timeouts, frames."""
        out: dict[str, int] = {}
        if self._bus is not None:
            bus = self._bus.stats
            out.update(bus_packets_sent=bus.instruction_packets, bus_packets_received=bus.status_packets,
                       bus_retries=bus.retries, bus_timeouts=bus.timeouts, bus_corrupt=bus.corrupt)
        if self._link is not None:
            link = self._link.stats
            out.update(friction_packets_sent=link.packets_sent, friction_packets_received=link.packets_received,
                       friction_retries=link.retries, friction_timeouts=link.timeouts)
        out["camera_frames"] = self._frames
        return out

    @property
    def bus(self) -> dxl.DynamixelBus:
        if self._bus is None:
            raise HandStateError(f"the {self.name} hand is not open")
        return self._bus

    @property
    def friction(self) -> FrictionLink:
        return self._require_link()

    # -- set-up ----------------------------------------------------------------------
    def _ids(self) -> dict[Finger, int]:
        return {f: self.config.motor(f).id for f in Finger}

    def _set_up_motors(self) -> None:
        bus, cfg = self.bus, self.config
        ids = self._ids()
        for finger, ident in ids.items():
            info = bus.ping(ident)
            dxl.model_check(info, cfg.motor(finger).model_number, f"{finger.value} motor", cfg.motor_port)
        for finger, ident in ids.items():
            bus.write(ident, dxl.TORQUE_ENABLE, 0)
            bus.write(ident, dxl.BUS_WATCHDOG, 0)  # also clears a tripped watchdog
            errors = bus.read(ident, dxl.HARDWARE_ERROR_STATUS)
            if errors:
                log.warning("%s motor (ID %d) reported %s: rebooting it", finger.value, ident,
                            "; ".join(dxl.hardware_error_words(errors)))
                bus.reboot(ident)
            for register, value in ((dxl.OPERATING_MODE, dxl.OperatingMode.CURRENT_BASED_POSITION),
                                    (dxl.CURRENT_LIMIT, self._current_limit_units)):
                if bus.read(ident, register) != value:  # EEPROM: written only when it differs
                    bus.write(ident, register, int(value))
            self._velocity_limit_units[finger] = bus.read(ident, dxl.VELOCITY_LIMIT)
            bus.write(ident, dxl.PROFILE_ACCELERATION, 0)
            bus.configure_indirect(ident)
        self._read()
        self._hold = {f: None for f in Finger}
        self._write({f: FingerCommand.hold() for f in Finger})
        for ident in ids.values():
            bus.write(ident, dxl.TORQUE_ENABLE, 1)
        units = self._watchdog_units()
        if units:
            for ident in ids.values():
                bus.write(ident, dxl.BUS_WATCHDOG, units)

    def _watchdog_units(self) -> int:
        return self.config.watchdog_ms // round(dxl.WATCHDOG_UNIT_S * 1000)

    # -- one period ------------------------------------------------------------------
    def _read(self) -> None:
        ids = self._ids()
        states = self.bus.sync_read_state([ids[Finger.LEFT], ids[Finger.RIGHT]])
        self._state = {f: states[ids[f]] for f in Finger}

    def _write(self, commands: Mapping[Finger, FingerCommand]) -> None:
        ids = self._ids()
        self._goals = {ids[f]: self._goal(f, commands[f]) for f in Finger}
        self.bus.sync_write_goals(self._goals)

    def _goal(self, finger: Finger, fc: FingerCommand) -> dxl.Goal:
        cal = self.config.calibration.finger(finger)
        present = self._state[finger].position_ticks
        speed = fc.speed_rad_s if fc.speed_rad_s is not None else self.config.profile_speed_rad_s
        motor_rad_s = speed * abs(cal.ticks_per_rad) * 2.0 * math.pi / dxl.TICKS_PER_REV
        velocity = min(dxl.velocity_units(motor_rad_s), self._velocity_limit_units.get(finger, 1023))
        current = min(dxl.current_units(fc.current_a), self._current_limit_units)
        if fc.drive is Drive.HOLD:
            self._clamped[finger] = None
            if self._hold[finger] is None:
                self._hold[finger] = present
            hold = self._hold[finger]
            assert hold is not None
            return dxl.Goal(hold, current, velocity)
        self._hold[finger] = None
        if fc.drive is Drive.SQUEEZE:
            self._clamped[finger] = None
            theta = cal.theta_rad(present)
            return dxl.Goal(cal.ticks(theta + CLOSING[finger] * SQUEEZE_MARGIN_RAD), current, velocity)
        low, high = self.config.range_rad(finger)
        target = min(max(fc.target_rad, low), high)
        self._clamped[finger] = target if target != fc.target_rad else None
        return dxl.Goal(cal.ticks(target), current, velocity)

    def _wait(self, duration_s: float) -> None:
        """Sleep until ``duration_s`` has passed since the previous step (not at all if that is past).

        The sleep goes through :attr:`keep_alive` (goals sent again every half Bus
        Watchdog); a wait longer than half the friction microcontroller's watchdog is cut
        into pieces with a friction query between them. So the watchdogs only stop the
        devices of a host that is gone.
        """
        remaining = duration_s - (self.clock.now() - self._last_t)
        link = self._require_link()
        info = link.info
        piece = info.watchdog_ms / 2000.0 if info is not None and info.watchdog_ms > 0 else math.inf
        KeepAliveClock(self.keep_alive, lambda: piece, link.query).sleep(remaining)
        self._last_t = self.clock.now()

    def _ping(self) -> None:
        """Feed the motors' Bus Watchdog: the last goals again (one packet, no answer)."""
        if self._goals and self._bus is not None and self._bus.is_open and self._fault is None:
            self._bus.sync_write_goals(self._goals)

    def _ping_every_s(self) -> float:
        units = self._watchdog_units()
        return units * dxl.WATCHDOG_UNIT_S / 2.0 if units else math.inf

    def _observe(self, capture: bool) -> Observation:
        link = self._require_link()
        cal = self.config.calibration
        theta = {f: cal.finger(f).theta_rad(self._state[f].position_ticks) for f in Finger}
        fault = self._motor_fault(theta)
        frame, frame_t = self._frame(capture) if fault is None else (None, None)
        if fault is None and frame is None and capture and self.camera is not None:
            fault = self._camera_fault()
        left, right = link.in_force()
        obs = Observation(
            t_s=self._last_t - self._t0,
            theta_left_rad=theta[Finger.LEFT],
            theta_right_rad=theta[Finger.RIGHT],
            friction_left=left,
            friction_right=right,
            moving_left=self._state[Finger.LEFT].moving,
            moving_right=self._state[Finger.RIGHT].moving,
            frame=frame,
            frame_t_s=frame_t,
            fault=None if fault is None else fault.fault,
            message="" if fault is None else fault.message,
        )
        if fault is not None and fault.fault in (Fault.COMMUNICATION, Fault.OVERLOAD):
            return self._latch(fault.fault, fault.message)
        return obs

    def _motor_fault(self, theta: Mapping[Finger, float]) -> _Latched | None:
        port = self.config.motor_port
        for finger in Finger:
            state = self._state[finger]
            name = f"{finger.value} motor (ID {state.ident}) on {port}"
            if state.hardware_error:
                return _Latched(Fault.OVERLOAD, f"{name}: hardware error: {'; '.join(state.errors)}; "
                                                f"its torque is {'on' if state.torque else 'off'}")
            if state.watchdog_tripped:
                return _Latched(Fault.COMMUNICATION, (
                    f"{name}: the bus watchdog stopped the motor (no instruction for more than "
                    f"{self.config.watchdog_ms} ms)"))
            if not state.torque:
                return _Latched(Fault.COMMUNICATION, f"{name}: torque is off without a hardware error "
                                                     "(did the motor lose power or reboot?)")
        for finger in Finger:
            limit = self._clamped[finger]
            if limit is not None and abs(theta[finger] - limit) <= JOINT_LIMIT_TOLERANCE_RAD \
                    and not self._state[finger].moving:
                return _Latched(Fault.JOINT_LIMIT, f"the {finger.value} finger stopped at its joint limit "
                                                   f"{math.degrees(limit):.1f} deg")
        return None

    def _frame(self, capture: bool) -> tuple[Any, float | None]:
        """The newest frame if it is new since the last one delivered, with its time since reset."""
        if not capture or self.camera is None:
            return None, None
        image, t = self.camera.latest()
        if image is None or t is None or (self._frame_t is not None and t <= self._frame_t):
            if self._waiting_since is None:
                self._waiting_since = self.clock.now()
            return None, None
        self._frame_t = t
        self._waiting_since = None
        self._frames += 1
        return image, t - self._t0

    def _camera_fault(self) -> _Latched | None:
        """Frames asked for, and none new, for longer than ``camera_timeout_s``."""
        if self._waiting_since is None:
            return None
        silent = self.clock.now() - self._waiting_since
        if silent > self.camera_timeout_s:
            return _Latched(Fault.COMMUNICATION, f"camera {self.config.camera_index!r}: no new frame for "
                                                 f"{silent:.2f} s of asking (more than {self.camera_timeout_s:g} s)")
        return None

    # -- faults and safety -----------------------------------------------------------
    def _latch(self, fault: Fault, message: str) -> Observation:
        if self._fault is None:
            log.error("%s hand: %s: %s", self.name, fault.value, message)
            self._fault = _Latched(fault, message)
            self._make_safe()
        return self._faulted()

    def _faulted(self) -> Observation:
        assert self._fault is not None
        cal = self.config.calibration
        theta = {f: cal.finger(f).theta_rad(self._state[f].position_ticks) if f in self._state else math.nan
                 for f in Finger}
        link = self._link
        left, right = link.in_force() if link is not None else SAFE_FRICTION
        return Observation(self._last_t - self._t0, theta[Finger.LEFT], theta[Finger.RIGHT], left, right,
                           fault=self._fault.fault, message=self._fault.message)

    def _make_safe(self) -> None:
        """Both surfaces high, both motors holding where they are; torque off where a hardware error stops holding.

        Best effort: a device that fails is logged and skipped.
        """
        bus, link = self._bus, self._link
        if bus is not None and bus.is_open:
            try:
                try:
                    self._read()
                except CommunicationError as exc:  # no answers: hold where they were last seen (a write needs none)
                    if len(self._state) < 2:
                        raise
                    log.warning("making the motors hold at their last known positions: %s", exc)
                self._hold = {f: None for f in Finger}
                self._clamped = {f: None for f in Finger}
                self._write({f: FingerCommand.hold() for f in Finger})
                for state in self._state.values():
                    if state.hardware_error:
                        bus.write(state.ident, dxl.TORQUE_ENABLE, 0)
            except VfoptError as exc:
                log.error("could not make the motors hold: %s", exc)
        if link is not None and link.is_open and link.commanded != SAFE_FRICTION:
            try:
                link.set(Friction.HIGH, Friction.HIGH)
            except VfoptError as exc:
                log.error("could not set both friction surfaces high: %s", exc)

    def _close_devices(self, *, safe: bool) -> None:
        bus, link = self._bus, self._link
        try:
            if safe:
                self._make_safe()
            if bus is not None and bus.is_open and self._state and safe:
                for state in self._state.values():
                    try:
                        bus.write(state.ident, dxl.BUS_WATCHDOG, 0)
                    except VfoptError as exc:
                        log.warning("could not disarm the bus watchdog: %s", exc)
        finally:
            if self.camera is not None and self._camera_open:
                self._camera_open = False
                self.camera.close()
            if link is not None:
                link.close()
            if bus is not None:
                bus.close()

    def _require_link(self) -> FrictionLink:
        if self._link is None:
            raise HandStateError(f"the {self.name} hand is not open")
        return self._link

    # -- signals ---------------------------------------------------------------------
    def _install_signals(self) -> None:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            return
        for signum in SIGNALS:
            self._previous_handlers[signum] = signal.getsignal(signum)
            signal.signal(signum, _raise_interrupted)

    def _restore_signals(self) -> None:
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()


def _raise_interrupted(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)
