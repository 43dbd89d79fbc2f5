r"""The emulated hand: the simulated plant behind emulated devices, on pseudo-terminals.

:class:`EmulatedRig` owns what a lab bench would have: a :class:`~vfopt.sim.plant.Plant`
(the TRUE hand and object of a problem), two XM430 motors on one emulated Dynamixel bus
(:mod:`vfopt.hardware.emulator.dynamixel`), the friction-servo microcontroller
(:mod:`vfopt.hardware.emulator.friction`), each on its own
:class:`~vfopt.hardware.emulator.pty.PtyServer`, and a camera (:class:`EmulatedCamera`,
frames rendered from the plant by :class:`~vfopt.sim.camera.SimCamera`).
:func:`make_emulated_hand` puts a :class:`~vfopt.hardware.hand.HardwareHand` in front of
it, so every motor and friction command crosses the emulated serial bytes.

Time is virtual (:class:`VirtualClock`): the host's ``sleep(s)`` first waits until both
ports have handled every byte written so far (:meth:`PtyServer.sync`), then advances the
plant by ``s`` in substeps of at most 1/30 s (as :class:`~vfopt.sim.SimHand` does), each
with the :class:`~vfopt.backends.Command` the emulators' registers mean at that time,
and after each substep writes the motors' present registers, records a camera snapshot,
and lets both watchdogs act. Reply timeouts stay wall time.

How registers map back to a :class:`~vfopt.backends.FingerCommand` (:meth:`EmulatedRig.drive`),
with :math:`\theta_g` the goal position through the rig's TRUE calibration, :math:`\theta`
the finger's present angle, :math:`c` the goal current and :math:`d = s(\theta_g - \theta)`
the distance of the goal beyond the present angle in the closing direction (:math:`s` =
-1 for the left finger, +1 for the right):

===========================================================  ==============================
registers                                                    command
===========================================================  ==============================
torque off, a hardware error, or a tripped bus watchdog      ``HOLD`` (the finger stops)
:math:`d >` half the squeeze margin and :math:`c <` the       ``SQUEEZE`` with :math:`c`
position current                                             (a goal beyond contact)
:math:`c \le` the hold current                               ``HOLD`` with :math:`c`
otherwise                                                    ``POSITION`` to :math:`\theta_g`
                                                             with :math:`c`
===========================================================  ==============================

The present position is the plant's true angle, plus the run's encoder calibration error
(``Faults.encoder_offset_std_rad`` and ``encoder_drift_std_rad_s``, drawn as
:class:`~vfopt.sim.SimHand` draws them), through the true calibration (which may differ
from the host's configured one), read with the plant's encoder noise when an instruction
reads it, so a seed gives the same draws as the simulator's. Frames are rendered with the
plant's camera calibration error and occlusion events, as the simulator's are.

Faults (:class:`RigFaults`, each seeded by the rig's seed): dropped, corrupted and late
replies and a port that vanishes (:class:`~vfopt.hardware.emulator.pty.LinkFaults`, per
link), a friction microcontroller that never acknowledges, a motor that reports an
overload at a given time, and dropped camera frames (:class:`~vfopt.sim.CameraSettings`'
``drop_rate`` and ``drop_burst``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from vfopt.backends import (
    SAFE_FRICTION,
    Command,
    Drive,
    Finger,
    FingerCommand,
    HandStateError,
    Observation,
    check_friction_change,
)
from vfopt.errors import ConfigError
from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.calibration import HandCalibration
from vfopt.hardware.config import HandConfig
from vfopt.hardware.emulator.dynamixel import DynamixelEmulator, EmulatedMotor
from vfopt.hardware.emulator.friction import FrictionServoEmulator
from vfopt.hardware.emulator.pty import LinkFaults, PtyServer
from vfopt.hardware.hand import CLOSING, SQUEEZE_MARGIN_RAD, HardwareHand
from vfopt.model.state import Friction, ObjectPose
from vfopt.sim.camera import CameraSettings, SimCamera, Snapshot
from vfopt.sim.faults import Faults
from vfopt.sim.hand import ENCODER_STREAM, MAX_SUBSTEP_S
from vfopt.sim.plant import Plant, PlantState

if TYPE_CHECKING:
    from vfopt.problem import Problem

log = logging.getLogger(__name__)

EMULATED_BAUD = 1_000_000
"""The emulated motors' baud rate (what the default configuration asks for)."""
EMULATED_LATENCY_MS = 50.0
EMULATED_FRICTION_TIMEOUT_S = 0.25
"""Reply timeouts of an emulated hand (motors: 2 x 50 + 2 ms; friction: 250 ms). The emulators answer in
well under a millisecond, but on a loaded machine their thread may wait tens of milliseconds for a CPU;
a timeout is wall time and does not change the virtual time, so a long one costs nothing but the wait
for a reply that is really lost."""
SYNC_TIMEOUT_S = 30.0
"""How long virtual time waits (wall time) for the emulators to handle what the host sent."""
CAMERA_WALK_BACK = 60
"""How many frames back the emulated capture looks for the newest one not dropped (2 s at 30 fps)."""


@dataclass(frozen=True, slots=True)
class RigFaults:
    """What goes wrong on the emulated devices (see the module docstring).

    Parameters
    ----------
    motor_link, friction_link
        Faults on each link's replies (:class:`LinkFaults`: drop, corrupt, late, vanish).
    friction_never_acks
        The friction microcontroller reads every line and answers none.
    from_s
        Rig time (the virtual clock, 0 when the rig starts: the first run's ``t_s``) from
        which the link faults and ``friction_never_acks`` act; before it the links are
        clean, so the hand can open. ``vanish_after`` counts replies from the start all
        the same.
    overload
        (finger, rig time s): that finger's motor reports an overload then (and, as its
        Shutdown register says, turns its torque off).
    """

    motor_link: LinkFaults = field(default_factory=LinkFaults)
    friction_link: LinkFaults = field(default_factory=LinkFaults)
    friction_never_acks: bool = False
    from_s: float = 0.0
    overload: tuple[Finger, float] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.from_s) and self.from_s >= 0):
            raise ConfigError(f"expected a time >= 0 s, found {self.from_s!r}", key="rig_faults.from_s")
        if self.overload is not None and not (math.isfinite(self.overload[1]) and self.overload[1] >= 0):
            raise ConfigError(f"expected an overload time >= 0 s, found {self.overload[1]!r}",
                              key="rig_faults.overload")

    @property
    def any(self) -> bool:
        return bool(self.motor_link.any or self.friction_link.any or self.friction_never_acks or self.overload)


class VirtualClock:
    """The rig's clock: :meth:`sleep` advances the plant (module docstring)."""

    def __init__(self, rig: EmulatedRig) -> None:
        self.rig = rig

    def now(self) -> float:
        return self.rig.now_s

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.rig.advance(seconds)


class EmulatedRig:
    """The plant, the emulated devices and their ports (module docstring); start/stop or a context manager.

    Parameters
    ----------
    problem
        The plant has ``problem.true_model`` at ``problem.start`` with ``problem.limits``.
    faults
        The plant's :class:`~vfopt.sim.Faults` (default: the default set).
    camera
        Camera settings of the rendered frames, or None for no camera.
    config
        The host's configuration the rig answers to: motor IDs, baud rates, currents (the
        ports are the rig's).
    true_calibration
        The rig's real finger <-> ticks maps (default: ``config.calibration``).
    rig_faults
        :class:`RigFaults`.
    seed
        Seeds the plant, the encoder noise, the frames and the link faults.
    """

    def __init__(self, problem: Problem, faults: Faults | None = None, camera: CameraSettings | None = None, *,
                 config: HandConfig | None = None, true_calibration: HandCalibration | None = None,
                 rig_faults: RigFaults | None = None, seed: int = 0) -> None:
        self.problem = problem
        self.config = config or HandConfig(motor_baud=EMULATED_BAUD)
        self.true_calibration = true_calibration or self.config.calibration
        self.plant = Plant(problem.true_model, problem.limits, Faults() if faults is None else faults)
        self.camera_settings = camera
        self.faults = rig_faults or RigFaults()
        self.seed = int(seed)
        self.clock = VirtualClock(self)
        self._epoch_s = 0.0
        self._rng = np.random.default_rng(self.seed)
        self.state: PlantState = self.plant.initial(problem.start)
        self._friction: tuple[Friction, Friction] = (Friction.HIGH, Friction.HIGH)
        cfg = self.config
        self.ids = {f: cfg.motor(f).id for f in Finger}
        self.motors = {f: EmulatedMotor(self.ids[f], baud=cfg.motor_baud, model_number=cfg.motor(f).model_number)
                       for f in Finger}
        self.bus = DynamixelEmulator(self.motors.values(), clock=lambda: self.now_s, on_read=self._encoder)
        self.servos = FrictionServoEmulator(self._on_friction, baud=cfg.friction_baud, clock=self.clock)
        self.motor_server = PtyServer(self.bus, seed=self.seed, name="motors")
        self.friction_server = PtyServer(self.servos, seed=self.seed + 1, name="friction servos")
        self._links_faulty = False
        self._sim_camera: SimCamera | None = None
        self._manual: dict[Finger, float] = {}
        self._readings: dict[Finger, tuple[PlantState, int]] = {}
        self._overloaded = False
        self._set_present(self.state)
        if self.faults.from_s == 0:
            self._inject(self.state)

    # -- life ------------------------------------------------------------------------
    def start(self) -> HandConfig:
        """Serve both devices; the host's configuration with the rig's ports."""
        motor_port = self.motor_server.start()
        friction_port = self.friction_server.start()
        if self.camera_settings is not None and self._sim_camera is None:
            self._sim_camera = SimCamera(self.problem.true_model, self.camera_settings, seed=self.seed,
                                         faults=self.plant.faults)
            self._record(self.state)
        return replace(self.config, motor_port=motor_port, friction_port=friction_port)

    def stop(self) -> None:
        self.motor_server.stop()
        self.friction_server.stop()

    def __enter__(self) -> EmulatedRig:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    # -- episode ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """The object back at the problem's start (as a person would put it back), the generators seeded."""
        self.seed = self.seed if seed is None else int(seed)
        self._rng = np.random.default_rng(self.seed)
        self._epoch_s = self.now_s
        with self.bus.lock:
            initial = self.plant.calibrate(self.plant.initial(self.problem.start),
                                           np.random.default_rng((self.seed, ENCODER_STREAM)))
            self.state = replace(initial, commanded=self._friction, reported=self._friction,
                                 friction=self._friction)
            self._set_present(self.state)
        if self._sim_camera is not None:
            self._sim_camera.reset(self.seed)
            self._record(self.state)

    def sync(self) -> None:
        """Wait until both devices have handled every byte the host wrote (long: a loaded machine is slow)."""
        for server in (self.motor_server, self.friction_server):
            if not server.sync(SYNC_TIMEOUT_S):
                log.warning("the emulated %s did not catch up within %g s", server.name, SYNC_TIMEOUT_S)

    @property
    def t_s(self) -> float:
        """Plant time: since the last reset."""
        return self.state.t_s

    @property
    def now_s(self) -> float:
        """The virtual clock: the time of the last reset plus the plant's time since."""
        return self._epoch_s + self.state.t_s

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` pass: sync both ports, then step the plant (module docstring)."""
        self.sync()
        n = max(1, math.ceil(seconds / MAX_SUBSTEP_S - 1e-9))
        dt = seconds / n
        for _ in range(n):
            with self.bus.lock:
                command = self.command()
            if command.friction != self.state.commanded:
                try:
                    check_friction_change(self.state.commanded, command.friction)
                except ConfigError as exc:  # the servos were told what drops the object: the plant keeps its own
                    log.error("emulated friction servos: %s; the plant keeps %s", exc, self.state.commanded)
                    self._friction = self.state.commanded
                    command = replace(command, friction_left=self._friction[0], friction_right=self._friction[1])
            state = self.plant.step(self.state, command, dt, self._rng)
            with self.bus.lock:
                self.state = state
                self._set_present(state)
                self._inject(state)
            self.bus.tick(self.now_s)
            self.servos.poll()
            if self._sim_camera is not None:
                self._record(state)

    # -- registers <-> commands ------------------------------------------------------
    def command(self) -> Command:
        """The command the emulators' state means now (module docstring)."""
        left, right = self._friction
        return Command(left, right, self.drive(Finger.LEFT), self.drive(Finger.RIGHT))

    def drive(self, finger: Finger) -> FingerCommand:
        """What ``finger``'s motor registers mean (the table of the module docstring)."""
        motor = self.motors[finger]
        if not motor.torque or motor.hardware_error or motor.watchdog_tripped:
            return FingerCommand.hold()
        cal = self.true_calibration.finger(finger)
        units = abs(motor.get(dxl.GOAL_CURRENT))
        current = units * dxl.CURRENT_UNIT_A
        goal = cal.theta_rad(motor.get(dxl.GOAL_POSITION))
        beyond = CLOSING[finger] * (goal - self.state.motor(finger).theta_rad)
        if beyond > SQUEEZE_MARGIN_RAD / 2 and units < dxl.current_units(self.config.position_current_a):
            return FingerCommand.squeeze(current)
        if units <= dxl.current_units(self.config.hold_current_a):
            return FingerCommand(Drive.HOLD, math.nan, current)
        profile = motor.get(dxl.PROFILE_VELOCITY)
        speed = None if profile == 0 else (dxl.units_to_rad_s(profile) * dxl.TICKS_PER_REV
                                           / (2.0 * math.pi * abs(cal.ticks_per_rad)))
        return FingerCommand(Drive.POSITION, goal, current, speed)

    def _set_present(self, state: PlantState) -> None:
        """Present position (noise-free), velocity, current and moving of both motors from the plant."""
        for finger, motor in self.motors.items():
            cal = self.true_calibration.finger(finger)
            m = state.motor(finger)
            theta = self._manual.get(finger, m.theta_rad + state.encoder_offset(finger))
            motor.set(dxl.PRESENT_POSITION, cal.ticks(theta))
            ticks_per_s = m.velocity_rad_s * cal.ticks_per_rad
            rpm = ticks_per_s * 60.0 / dxl.TICKS_PER_REV
            motor.set(dxl.PRESENT_VELOCITY, round(rpm / dxl.VELOCITY_UNIT_RPM))
            motor.set(dxl.MOVING, int(m.moving and motor.torque))
            driven = motor.torque and (m.moving or m.drive is Drive.SQUEEZE)
            motor.set(dxl.PRESENT_CURRENT, motor.get(dxl.GOAL_CURRENT) if driven else 0)

    def _encoder(self, motor: EmulatedMotor) -> None:
        """An encoder reading as an instruction reads the present position: with the plant's noise.

        One reading per plant state: a host that reads again before the plant moves (a
        retry after a lost reply) gets the same value, and the generator the same draws
        whatever the link does.
        """
        finger = Finger.LEFT if motor is self.motors[Finger.LEFT] else Finger.RIGHT
        cached = self._readings.get(finger)
        if cached is not None and cached[0] is self.state:
            motor.set(dxl.PRESENT_POSITION, cached[1])
            return
        theta = self._manual.get(finger, self.state.motor(finger).theta_rad + self.state.encoder_offset(finger))
        noise = self.plant.faults.encoder_noise_rad
        if noise > 0 and finger not in self._manual:
            theta += noise * float(self._rng.standard_normal())
        ticks = self.true_calibration.finger(finger).ticks(theta)
        self._readings[finger] = (self.state, ticks)
        motor.set(dxl.PRESENT_POSITION, ticks)

    def _on_friction(self, left: Friction, right: Friction) -> None:
        self._friction = (left, right)

    def _inject(self, state: PlantState) -> None:
        faults = self.faults
        if not self._links_faulty and (self.now_s >= faults.from_s - 1e-9):
            self._links_faulty = True
            self.motor_server.faults = faults.motor_link
            self.friction_server.faults = faults.friction_link
            self.servos.never_ack = faults.friction_never_acks
        overload = faults.overload
        if overload is not None and not self._overloaded and self.now_s >= overload[1] - 1e-9:
            self._overloaded = True
            self.motors[overload[0]].set_hardware_error(dxl.HardwareError.OVERLOAD)
            log.info("emulated %s motor: overload at %.3f s", overload[0].value, state.t_s)

    # -- a person at the bench -------------------------------------------------------
    def place_finger(self, finger: Finger, theta_rad: float | None) -> None:
        """Hold ``finger`` at ``theta_rad`` by hand (no object; torque should be off), or let go (None).

        What ``vfopt hw calibrate --emulated`` does when it asks for a pose.
        """
        with self.bus.lock:
            if theta_rad is None:
                self._manual.pop(finger, None)
            else:
                self._manual[finger] = float(theta_rad)
            self._readings.pop(finger, None)
            self._set_present(self.state)

    # -- camera ----------------------------------------------------------------------
    def _record(self, state: PlantState) -> None:
        assert self._sim_camera is not None
        self._sim_camera.record(Snapshot(state.t_s, state.left.theta_rad, state.right.theta_rad, state.pose))

    def frame(self) -> tuple[np.ndarray | None, float | None]:
        """The newest frame captured and not dropped, and its capture time on the rig's clock."""
        camera = self._sim_camera
        if camera is None:
            return None, None
        n = camera.frame_index(self.t_s)
        if n is None:
            return None, None
        k = n
        while k >= 0 and k > n - CAMERA_WALK_BACK and camera.dropped(k):
            k -= 1
        if k < 0 or camera.dropped(k):
            return None, None
        fps, latency = camera.settings.fps, camera.settings.latency_s
        image, exposed = camera.frame((k + 0.5) / fps + latency)
        if image is None or exposed is None:
            return None, None
        return image, self._epoch_s + exposed


class EmulatedCamera:
    """A :class:`~vfopt.hardware.camera.FrameSource` over the rig's rendered frames."""

    def __init__(self, rig: EmulatedRig) -> None:
        self.rig = rig
        self._last: tuple[float, np.ndarray] | None = None

    def open(self) -> None:
        if self.rig.camera_settings is None:
            raise ConfigError("the emulated rig has no camera settings", key="camera")

    def close(self) -> None:
        self._last = None

    def latest(self) -> tuple[np.ndarray | None, float | None]:
        image, t = self.rig.frame()
        if image is None or t is None:
            return (None, None) if self._last is None else (self._last[1], self._last[0])
        self._last = (t, image)
        return image, t


class EmulatedHand(HardwareHand):
    """A :class:`HardwareHand` over an :class:`EmulatedRig`: it starts the rig on open and stops it on close.

    ``reset(seed)`` also puts the object back at the start and seeds the rig (as the
    simulator does), so the emulated hand is deterministic for a seed; ``true_pose``
    reads the plant (ground truth, for the run's metrics).
    """

    deterministic = True

    def __init__(self, rig: EmulatedRig, **kwargs: object) -> None:
        camera = EmulatedCamera(rig) if rig.camera_settings is not None else None
        super().__init__(rig.config, clock=rig.clock, camera=camera, **kwargs)  # type: ignore[arg-type]
        self.rig = rig

    def open(self) -> None:
        if self._open:
            return
        self.config = self.rig.start()
        try:
            super().open()
        except BaseException:
            self.rig.stop()
            raise

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.rig.stop()

    def reset(self, seed: int | None = None) -> Observation:
        if not self._open:
            raise HandStateError(f"the {self.name} hand is not open: use it as a context manager or call open()")
        link = self.friction
        if link.commanded != SAFE_FRICTION:
            link.set(*SAFE_FRICTION)
        link.wait_in_force()
        self.rig.sync()
        self.rig.reset(seed)
        return super().reset(seed)

    def true_pose(self) -> ObjectPose:
        return self.rig.state.pose


def make_emulated_hand(
    problem: Problem,
    faults: Faults | None = None,
    camera_settings: CameraSettings | None = None,
    *,
    rig_faults: RigFaults | None = None,
    config: HandConfig | None = None,
    true_calibration: HandCalibration | None = None,
    seed: int = 0,
    **hand_options: object,
) -> EmulatedHand:
    """A :class:`HardwareHand` whose devices are emulators over the plant of ``problem`` (unopened).

    ``config`` is the host's configuration (default: :class:`HandConfig` at 1 Mbps, the
    problem's friction switching time and finger speed; its ports are replaced by the
    rig's); ``hand_options`` go to :class:`HardwareHand` (``retries``, ``latency_ms``
    (default :data:`EMULATED_LATENCY_MS`), ``friction_timeout_s``, ...).
    """
    if config is None:
        limits = problem.limits
        config = HandConfig(motor_baud=EMULATED_BAUD, friction_switch_s=limits.friction_switch_s,
                            profile_speed_rad_s=limits.max_finger_speed_rad_s)
    rig = EmulatedRig(problem, faults, camera_settings, config=config, true_calibration=true_calibration,
                      rig_faults=rig_faults, seed=seed)
    hand_options.setdefault("name", "emulated")
    hand_options.setdefault("latency_ms", EMULATED_LATENCY_MS)
    hand_options.setdefault("friction_timeout_s", EMULATED_FRICTION_TIMEOUT_S)
    return EmulatedHand(rig, **hand_options)


__all__ = ["EmulatedCamera", "EmulatedHand", "EmulatedRig", "RigFaults", "VirtualClock", "make_emulated_hand"]
