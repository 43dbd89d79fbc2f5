"""The two XM430-W350 finger motors on one Dynamixel bus, over dynamixel-sdk (Protocol 2.0).

The XM430 control table is here and only here (:data:`CONTROL_TABLE`; REFERENCE.md section
7, the ROBOTIS e-Manual for the XM430-W350): addresses, sizes, access, the EEPROM/RAM split
and units (4096 ticks per revolution, 2.69 mA and 0.229 rpm per unit, 20 ms per Bus
Watchdog unit).

:class:`DynamixelBus` owns the serial port (a lock around it: one transaction at a time)
and does, per control period, one read and one write for both motors:

- :meth:`~DynamixelBus.sync_read_state`: one (Fast) Sync Read of a 14-byte block mapped by
  the motors' Indirect Addresses (:data:`STATE_LAYOUT`): present position, velocity and
  current, moving, hardware error status, bus watchdog and torque enable. The registers are
  not contiguous (70 to 135), so the block is what the protocol provides for this. Fast Sync
  Read (one status packet for all motors) is used when the SDK has it and every motor's
  firmware is v45 or later;
- :meth:`~DynamixelBus.sync_write_goals`: one Sync Write of goal current, profile velocity
  and goal position (:data:`GOAL_LAYOUT`, also through Indirect Addresses).

Every instruction that fails is retried a bounded number of times; what is left after that
raises :class:`~vfopt.errors.CommunicationError` (no answer, a corrupt answer, a port that
went away) or :class:`~vfopt.errors.DeviceFaultError` (the motor answered with an error
number: an access or range error). Result codes (:class:`Result`), error numbers
(:func:`vfopt.hardware.protocol2.describe_error`) and hardware-error bits
(:class:`HardwareError`) are all put into words.

dynamixel-sdk 4.1.0 does not byte-stuff what it sends (its ``addStuffing`` result is
dropped), so a packet whose data holds ``FF FF FD`` would be misread by the motors: the bus
refuses to send one (:func:`check_unstuffed`). With the values this driver writes that
only happens for goal positions near -131,073 ticks, far outside the fingers' range.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import math
import select
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from vfopt.errors import CommunicationError, ConfigError, DeviceFaultError
from vfopt.hardware.protocol2 import ALERT_BIT, BROADCAST_ID, MAX_ID, describe_error

log = logging.getLogger(__name__)

try:
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:  # pragma: no cover - not POSIX
    PORT_ERRORS = (OSError,)
"""What a failing serial port raises (pyserial's SerialException is an OSError; tcflush raises termios.error)."""
READ_WAIT_S = 0.0005
"""Longest a read of the port waits for bytes before the SDK checks its timeout again."""

# ---------------------------------------------------------------------------------------
# Units
# ---------------------------------------------------------------------------------------

TICKS_PER_REV = 4096
"""Position resolution: ticks per motor revolution."""
CURRENT_UNIT_A = 0.00269
"""Goal / Present Current and Current Limit: A per unit."""
VELOCITY_UNIT_RPM = 0.229
"""Present Velocity, Profile Velocity, Velocity Limit: rpm per unit."""
PROFILE_ACCELERATION_UNIT_RPM2 = 214.577
"""Profile Acceleration: rev/min^2 per unit."""
WATCHDOG_UNIT_S = 0.020
"""Bus Watchdog: s per unit (1..127)."""
XM430_W350 = 1020
"""Model number of the XM430-W350."""
FAST_SYNC_READ_FIRMWARE = 45
"""X-series firmware from which Fast Sync Read is supported."""

MODEL_NAMES = {1020: "XM430-W350", 1030: "XM430-W210", 1120: "XM540-W270", 1130: "XM540-W150",
               1060: "XL430-W250", 1200: "XC430-W150", 1070: "XC430-W240"}

BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000,
              7: 4_500_000}
"""Baud Rate register value -> bits per second."""
SCAN_BAUDS = (57600, 1_000_000, 115200, 2_000_000, 3_000_000, 4_000_000, 9600)
"""What :meth:`DynamixelBus.scan` tries by default (the original's rate first)."""


def current_units(current_a: float) -> int:
    """Amperes to current units (rounded)."""
    return round(current_a / CURRENT_UNIT_A)


def velocity_units(motor_rad_s: float) -> int:
    """A motor speed (rad/s) to velocity units, at least 1 (0 would mean "no limit" in a profile)."""
    rpm = abs(motor_rad_s) * 60.0 / (2.0 * math.pi)
    return max(1, round(rpm / VELOCITY_UNIT_RPM))


def units_to_rad_s(units: int) -> float:
    """Velocity units to a motor speed in rad/s."""
    return units * VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0


# ---------------------------------------------------------------------------------------
# The control table
# ---------------------------------------------------------------------------------------


class Access(enum.Enum):
    R = "R"
    RW = "RW"


class Area(enum.Enum):
    EEPROM = "EEPROM"  # writable only with torque off
    RAM = "RAM"


@dataclass(frozen=True, slots=True)
class Register:
    """One item of the control table.

    ``minimum``/``maximum`` bound what a write may set (None: the size's range);
    ``initial`` is the factory value (what the emulator starts with).
    """

    name: str
    address: int
    size: int
    access: Access = Access.RW
    initial: int = 0
    signed: bool = False
    minimum: int | None = None
    maximum: int | None = None
    unit: str = ""

    @property
    def area(self) -> Area:
        return Area.EEPROM if self.address < 64 else Area.RAM

    @property
    def end(self) -> int:
        return self.address + self.size

    def encode(self, value: int) -> bytes:
        return int(value).to_bytes(self.size, "little", signed=self.signed and value < 0)

    def decode(self, data: bytes) -> int:
        return int.from_bytes(data, "little", signed=self.signed)

    def check(self, value: int) -> None:
        """Raise :class:`ConfigError` if ``value`` is not one this register takes."""
        lo = self.minimum if self.minimum is not None else (-(1 << (8 * self.size - 1)) if self.signed else 0)
        hi = self.maximum if self.maximum is not None else (
            (1 << (8 * self.size - 1)) - 1 if self.signed else (1 << (8 * self.size)) - 1)
        if not (isinstance(value, int) and lo <= value <= hi):
            raise ConfigError(f"expected {lo}..{hi} for {self.name} ({self.address}), found {value!r}")


def _r(name: str, address: int, size: int, access: Access = Access.RW, initial: int = 0, signed: bool = False,
       minimum: int | None = None, maximum: int | None = None, unit: str = "") -> Register:
    return Register(name, address, size, access, initial, signed, minimum, maximum, unit)


R, RW = Access.R, Access.RW
MODEL_NUMBER = _r("Model Number", 0, 2, R, XM430_W350)
MODEL_INFORMATION = _r("Model Information", 2, 4, R)
FIRMWARE_VERSION = _r("Firmware Version", 6, 1, R, 48)
ID = _r("ID", 7, 1, RW, 1, maximum=MAX_ID)
BAUD_RATE = _r("Baud Rate", 8, 1, RW, 1, maximum=7)
RETURN_DELAY_TIME = _r("Return Delay Time", 9, 1, RW, 250, maximum=254, unit="2 us")
DRIVE_MODE = _r("Drive Mode", 10, 1, RW, 0, maximum=13)
OPERATING_MODE = _r("Operating Mode", 11, 1, RW, 3, maximum=16)
SECONDARY_ID = _r("Secondary(Shadow) ID", 12, 1, RW, 255)
PROTOCOL_TYPE = _r("Protocol Type", 13, 1, RW, 2, minimum=1, maximum=2)
HOMING_OFFSET = _r("Homing Offset", 20, 4, RW, 0, True, -1_044_479, 1_044_479, "tick")
MOVING_THRESHOLD = _r("Moving Threshold", 24, 4, RW, 10, maximum=1023, unit="0.229 rpm")
TEMPERATURE_LIMIT = _r("Temperature Limit", 31, 1, RW, 80, maximum=100, unit="degC")
MAX_VOLTAGE_LIMIT = _r("Max Voltage Limit", 32, 2, RW, 160, minimum=60, maximum=160, unit="0.1 V")
MIN_VOLTAGE_LIMIT = _r("Min Voltage Limit", 34, 2, RW, 95, minimum=60, maximum=160, unit="0.1 V")
PWM_LIMIT = _r("PWM Limit", 36, 2, RW, 885, maximum=885)
CURRENT_LIMIT = _r("Current Limit", 38, 2, RW, 1193, maximum=1193, unit="2.69 mA")
ACCELERATION_LIMIT = _r("Acceleration Limit", 40, 4, RW, 32767, maximum=32767, unit="214.577 rev/min^2")
VELOCITY_LIMIT = _r("Velocity Limit", 44, 4, RW, 200, maximum=1023, unit="0.229 rpm")
MAX_POSITION_LIMIT = _r("Max Position Limit", 48, 4, RW, 4095, maximum=4095, unit="tick")
MIN_POSITION_LIMIT = _r("Min Position Limit", 52, 4, RW, 0, maximum=4095, unit="tick")
SHUTDOWN = _r("Shutdown", 63, 1, RW, 52)
TORQUE_ENABLE = _r("Torque Enable", 64, 1, RW, 0, maximum=1)
LED = _r("LED", 65, 1, RW, 0, maximum=1)
STATUS_RETURN_LEVEL = _r("Status Return Level", 68, 1, RW, 2, maximum=2)
REGISTERED_INSTRUCTION = _r("Registered Instruction", 69, 1, R)
HARDWARE_ERROR_STATUS = _r("Hardware Error Status", 70, 1, R)
VELOCITY_I_GAIN = _r("Velocity I Gain", 76, 2, RW, 1920, maximum=16383)
VELOCITY_P_GAIN = _r("Velocity P Gain", 78, 2, RW, 100, maximum=16383)
POSITION_D_GAIN = _r("Position D Gain", 80, 2, RW, 0, maximum=16383)
POSITION_I_GAIN = _r("Position I Gain", 82, 2, RW, 0, maximum=16383)
POSITION_P_GAIN = _r("Position P Gain", 84, 2, RW, 800, maximum=16383)
FEEDFORWARD_2ND_GAIN = _r("Feedforward 2nd Gain", 88, 2, RW, 0, maximum=16383)
FEEDFORWARD_1ST_GAIN = _r("Feedforward 1st Gain", 90, 2, RW, 0, maximum=16383)
BUS_WATCHDOG = _r("Bus Watchdog", 98, 1, RW, 0, True, -1, 127, "20 ms")
GOAL_PWM = _r("Goal PWM", 100, 2, RW, 0, True, -885, 885)
GOAL_CURRENT = _r("Goal Current", 102, 2, RW, 0, True, -1193, 1193, "2.69 mA")
GOAL_VELOCITY = _r("Goal Velocity", 104, 4, RW, 0, True, -1023, 1023, "0.229 rpm")
PROFILE_ACCELERATION = _r("Profile Acceleration", 108, 4, RW, 0, maximum=32767, unit="214.577 rev/min^2")
PROFILE_VELOCITY = _r("Profile Velocity", 112, 4, RW, 0, maximum=32767, unit="0.229 rpm")
GOAL_POSITION = _r("Goal Position", 116, 4, RW, 0, True, -1_048_575, 1_048_575, "tick")
REALTIME_TICK = _r("Realtime Tick", 120, 2, R, unit="ms")
MOVING = _r("Moving", 122, 1, R)
MOVING_STATUS = _r("Moving Status", 123, 1, R)
PRESENT_PWM = _r("Present PWM", 124, 2, R, signed=True)
PRESENT_CURRENT = _r("Present Current", 126, 2, R, signed=True, unit="2.69 mA")
PRESENT_VELOCITY = _r("Present Velocity", 128, 4, R, signed=True, unit="0.229 rpm")
PRESENT_POSITION = _r("Present Position", 132, 4, R, signed=True, unit="tick")
VELOCITY_TRAJECTORY = _r("Velocity Trajectory", 136, 4, R, signed=True)
POSITION_TRAJECTORY = _r("Position Trajectory", 140, 4, R, signed=True)
PRESENT_INPUT_VOLTAGE = _r("Present Input Voltage", 144, 2, R, 120, unit="0.1 V")
PRESENT_TEMPERATURE = _r("Present Temperature", 146, 1, R, 30, unit="degC")

INDIRECT_ADDRESS_1 = 168
INDIRECT_DATA_1 = 224
INDIRECT_SLOTS = 28
"""Indirect Address n (168 + 2(n-1), 2 bytes) maps Indirect Data n (224 + n - 1, 1 byte) onto a RAM address."""

INDIRECT_ADDRESSES = tuple(
    _r(f"Indirect Address {n + 1}", INDIRECT_ADDRESS_1 + 2 * n, 2, RW, INDIRECT_DATA_1 + n, minimum=64, maximum=661)
    for n in range(INDIRECT_SLOTS)
)
INDIRECT_DATA = tuple(_r(f"Indirect Data {n + 1}", INDIRECT_DATA_1 + n, 1) for n in range(INDIRECT_SLOTS))

CONTROL_TABLE: tuple[Register, ...] = (
    MODEL_NUMBER, MODEL_INFORMATION, FIRMWARE_VERSION, ID, BAUD_RATE, RETURN_DELAY_TIME, DRIVE_MODE,
    OPERATING_MODE, SECONDARY_ID, PROTOCOL_TYPE, HOMING_OFFSET, MOVING_THRESHOLD, TEMPERATURE_LIMIT,
    MAX_VOLTAGE_LIMIT, MIN_VOLTAGE_LIMIT, PWM_LIMIT, CURRENT_LIMIT, ACCELERATION_LIMIT, VELOCITY_LIMIT,
    MAX_POSITION_LIMIT, MIN_POSITION_LIMIT, SHUTDOWN, TORQUE_ENABLE, LED, STATUS_RETURN_LEVEL,
    REGISTERED_INSTRUCTION, HARDWARE_ERROR_STATUS, VELOCITY_I_GAIN, VELOCITY_P_GAIN, POSITION_D_GAIN,
    POSITION_I_GAIN, POSITION_P_GAIN, FEEDFORWARD_2ND_GAIN, FEEDFORWARD_1ST_GAIN, BUS_WATCHDOG, GOAL_PWM,
    GOAL_CURRENT, GOAL_VELOCITY, PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION, REALTIME_TICK, MOVING,
    MOVING_STATUS, PRESENT_PWM, PRESENT_CURRENT, PRESENT_VELOCITY, PRESENT_POSITION, VELOCITY_TRAJECTORY,
    POSITION_TRAJECTORY, PRESENT_INPUT_VOLTAGE, PRESENT_TEMPERATURE, *INDIRECT_ADDRESSES, *INDIRECT_DATA,
)
"""The XM430-W350 control table (Indirect Address/Data 29-56 at 578-661 are not used and not listed)."""


class OperatingMode(enum.IntEnum):
    CURRENT = 0
    VELOCITY = 1
    POSITION = 3
    EXTENDED_POSITION = 4
    CURRENT_BASED_POSITION = 5
    PWM = 16


class HardwareError(enum.IntFlag):
    """The bits of Hardware Error Status (70) and Shutdown (63)."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


_HARDWARE_WORDS = {
    HardwareError.INPUT_VOLTAGE: "input voltage error (outside the voltage limits)",
    HardwareError.OVERHEATING: "overheating (above the temperature limit)",
    HardwareError.MOTOR_ENCODER: "motor encoder error",
    HardwareError.ELECTRICAL_SHOCK: "electrical shock (a short, or too little power to drive the motor)",
    HardwareError.OVERLOAD: "overload (a persistent load above the maximum output)",
}


def hardware_error_words(bits: int) -> tuple[str, ...]:
    """Each set bit of a Hardware Error Status in words."""
    words = [_HARDWARE_WORDS[flag] for flag in HardwareError if bits & flag]
    unknown = bits & ~sum(HardwareError)
    if unknown:
        words.append(f"unknown bits 0x{unknown:02X}")
    return tuple(words)


class Result(enum.IntEnum):
    """dynamixel-sdk's communication result codes (robotis_def.py), with what each means."""

    SUCCESS = 0
    PORT_BUSY = -1000
    TX_FAIL = -1001
    RX_FAIL = -1002
    TX_ERROR = -2000
    RX_WAITING = -3000
    RX_TIMEOUT = -3001
    RX_CORRUPT = -3002
    NOT_AVAILABLE = -9000

    @property
    def words(self) -> str:
        return _RESULT_WORDS[self]


_RESULT_WORDS = {
    Result.SUCCESS: "success",
    Result.PORT_BUSY: "the port is busy with another transaction",
    Result.TX_FAIL: "the instruction packet could not be written to the port",
    Result.RX_FAIL: "no status packet could be read from the port",
    Result.TX_ERROR: "the instruction packet is malformed (longer than the SDK's buffer)",
    Result.RX_WAITING: "a status packet is still arriving",
    Result.RX_TIMEOUT: "no status packet arrived before the timeout (is the motor powered, on this ID and baud rate?)",
    Result.RX_CORRUPT: "the status packet was corrupt (bad header, length or CRC)",
    Result.NOT_AVAILABLE: "the protocol does not support this instruction",
}


def result_words(code: int) -> str:
    try:
        return Result(code).words
    except ValueError:
        return f"unknown result code {code}"


# ---------------------------------------------------------------------------------------
# What one control period reads and writes
# ---------------------------------------------------------------------------------------

STATE_LAYOUT: tuple[Register, ...] = (PRESENT_POSITION, PRESENT_VELOCITY, PRESENT_CURRENT, MOVING,
                                      HARDWARE_ERROR_STATUS, BUS_WATCHDOG, TORQUE_ENABLE)
"""The registers of the per-period read, in the order of the indirect block."""
GOAL_LAYOUT: tuple[Register, ...] = (GOAL_CURRENT, PROFILE_VELOCITY, GOAL_POSITION)
"""The registers of the per-period write, in the order of the indirect block."""
STATE_BYTES = sum(r.size for r in STATE_LAYOUT)
GOAL_BYTES = sum(r.size for r in GOAL_LAYOUT)
STATE_ADDRESS = INDIRECT_DATA_1
GOAL_ADDRESS = INDIRECT_DATA_1 + STATE_BYTES


def indirect_table() -> bytes:
    """The Indirect Addresses 1.. that map :data:`STATE_LAYOUT` then :data:`GOAL_LAYOUT` (one write at 168)."""
    out = bytearray()
    for register in STATE_LAYOUT + GOAL_LAYOUT:
        for k in range(register.size):
            out += (register.address + k).to_bytes(2, "little")
    return bytes(out)


def _split(layout: Sequence[Register], data: bytes) -> list[int]:
    values, i = [], 0
    for register in layout:
        values.append(register.decode(bytes(data[i: i + register.size])))
        i += register.size
    return values


@dataclass(frozen=True, slots=True)
class MotorInfo:
    """What a ping finds."""

    ident: int
    model_number: int
    firmware_version: int
    baud: int

    @property
    def model(self) -> str:
        return MODEL_NAMES.get(self.model_number, f"model {self.model_number}")


@dataclass(frozen=True, slots=True)
class MotorState:
    """One motor at one read (raw units; see the properties for SI)."""

    ident: int
    position_ticks: int
    velocity_units: int
    current_units: int
    moving: bool
    hardware_error: int
    watchdog: int
    torque: bool

    @classmethod
    def from_block(cls, ident: int, data: bytes) -> MotorState:
        position, velocity, current, moving, error, watchdog, torque = _split(STATE_LAYOUT, data)
        return cls(ident, position, velocity, current, bool(moving), error, watchdog, bool(torque))

    @property
    def velocity_rad_s(self) -> float:
        """Motor speed, rad/s."""
        return units_to_rad_s(self.velocity_units)

    @property
    def current_a(self) -> float:
        return self.current_units * CURRENT_UNIT_A

    @property
    def watchdog_tripped(self) -> bool:
        """The Bus Watchdog stopped the motor (its register reads -1)."""
        return self.watchdog < 0

    @property
    def errors(self) -> tuple[str, ...]:
        return hardware_error_words(self.hardware_error)


@dataclass(frozen=True, slots=True)
class Goal:
    """One motor's per-period command: goal position, goal current and profile velocity (raw units)."""

    position_ticks: int
    current_units: int
    profile_velocity_units: int

    def encode(self) -> bytes:
        values = (self.current_units, self.profile_velocity_units, self.position_ticks)
        out = b""
        for register, value in zip(GOAL_LAYOUT, values):
            register.check(value)
            out += register.encode(value)
        return out


@dataclass(frozen=True, slots=True)
class BusStats:
    """What crossed the bus: instruction and status packets, retries, and why attempts failed."""

    instruction_packets: int = 0
    status_packets: int = 0
    retries: int = 0
    timeouts: int = 0
    corrupt: int = 0
    failures: int = 0


def check_unstuffed(data: bytes, what: str) -> None:
    """Refuse data holding FF FF FD: dynamixel-sdk 4.1.0 would send it unstuffed (module docstring)."""
    if b"\xff\xff\xfd" in bytes(data):
        raise ConfigError(f"{what}: the data {bytes(data).hex(' ')} holds FF FF FD, which needs byte stuffing "
                          "that dynamixel-sdk does not do on transmit")


# ---------------------------------------------------------------------------------------
# The bus
# ---------------------------------------------------------------------------------------


class DynamixelBus:
    """The motors' serial bus through dynamixel-sdk; use as a context manager (or ``open``/``close``).

    Parameters
    ----------
    port
        Serial device (``/dev/ttyUSB0``, the udev rule's ``/dev/vf-hand-motors``, or an
        emulator's pseudo-terminal).
    baud
        Bits per second, as set in the motors' Baud Rate register.
    retries
        How many times a failed instruction is sent again before giving up.
    latency_ms
        The USB adapter's latency timer: a status packet is waited for
        ``2 * latency_ms + 2`` ms plus its time on the wire (the SDK's rule, with its 16 ms
        default; 1 ms after ``echo 1 > /sys/bus/usb-serial/devices/ttyUSB0/latency_timer``).
    names
        Motor ID -> name for messages ("left motor").
    fast
        Use Fast Sync Read: None decides from the SDK and the firmware the motors report
        when pinged.
    """

    def __init__(self, port: str, baud: int = 57600, *, retries: int = 3, latency_ms: float = 16.0,
                 names: Mapping[int, str] | None = None, fast: bool | None = None) -> None:
        if not (isinstance(retries, int) and retries >= 0):
            raise ConfigError(f"expected retries >= 0, found {retries!r}", key="retries")
        if not (math.isfinite(latency_ms) and latency_ms > 0):
            raise ConfigError(f"expected a latency > 0 ms, found {latency_ms!r}", key="latency_ms")
        self.port = port
        self.baud = int(baud)
        self.retries = retries
        self.latency_ms = float(latency_ms)
        self.names = dict(names or {})
        self.fast = fast
        self._lock = threading.RLock()
        self._sdk: Any = None
        self._port: Any = None
        self._handler: Any = None
        self._readers: dict[tuple[int, ...], Any] = {}
        self._firmware: dict[int, int] = {}
        self._counts = {name: 0 for name in BusStats.__dataclass_fields__}

    # -- life ------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._port is not None

    def open(self) -> None:
        """Open the port at :attr:`baud`; :class:`CommunicationError` naming the port if it cannot be."""
        if self._port is not None:
            return
        from vfopt.hardware import available

        why_not = available()
        if why_not is not None:
            raise ConfigError(f"the motor bus needs dynamixel-sdk: {why_not}")
        import dynamixel_sdk

        self._sdk = dynamixel_sdk
        port = _latency_port(dynamixel_sdk, self.port, self.latency_ms)
        try:
            if not port.setBaudRate(self.baud):
                raise ConfigError(f"expected a baud rate dynamixel-sdk supports, found {self.baud}", key="motor_baud")
        except PORT_ERRORS as exc:
            raise CommunicationError(f"cannot open the port: {_reason(exc)}", device="motor bus",
                                     port=self.port) from exc
        self._port = port
        self._handler = dynamixel_sdk.PacketHandler(2.0)
        self._readers.clear()

    def close(self) -> None:
        with self._lock:
            port, self._port = self._port, None
            if port is not None:
                try:
                    port.closePort()
                except PORT_ERRORS as exc:
                    log.warning("closing %s: %s", self.port, exc)

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- single motors ---------------------------------------------------------------
    def ping(self, ident: int, retries: int | None = None) -> MotorInfo:
        """Model number and firmware version of motor ``ident`` (a ping, then a read of Firmware Version)."""
        model = self._attempt(f"ping of ID {ident}", [ident], lambda: self._handler.ping(self._port, ident),
                              retries=retries)
        firmware = self.read(ident, FIRMWARE_VERSION, retries=retries)
        self._firmware[ident] = firmware
        return MotorInfo(ident, model, firmware, self.baud)

    def scan(self, ids: Iterable[int] | None = None, bauds: Iterable[int] = SCAN_BAUDS) -> list[MotorInfo]:
        """Every motor answering a broadcast ping, at each baud rate of ``bauds`` (only IDs in ``ids``).

        The port is left at :attr:`baud`.
        """
        wanted = set(range(MAX_ID + 1) if ids is None else ids)
        found: list[MotorInfo] = []
        try:
            for baud in bauds:
                with self._lock:
                    self._require_open()
                    if not self._port.setBaudRate(baud):
                        raise ConfigError(f"expected a baud rate dynamixel-sdk supports, found {baud}", key="baud")
                    replies, result = self._handler.broadcastPing(self._port)
                    self._count_packets(1, len(replies))
                for ident, (model, firmware) in sorted(replies.items()):
                    if ident in wanted:
                        found.append(MotorInfo(ident, model, firmware, baud))
                log.info("scan at %d baud: %s (%s)", baud, sorted(replies), result_words(result))
        except PORT_ERRORS as exc:
            raise CommunicationError(f"scan failed: {_reason(exc)}", device="motor bus", port=self.port) from exc
        finally:
            with self._lock, contextlib.suppress(*PORT_ERRORS):
                if self._port is not None:
                    self._port.setBaudRate(self.baud)
        return found

    def read(self, ident: int, register: Register, retries: int | None = None) -> int:
        """The value of ``register`` on motor ``ident``."""
        data = self._attempt(
            f"read of {register.name} ({register.address})", [ident],
            lambda: self._handler.readTxRx(self._port, ident, register.address, register.size), retries=retries)
        return register.decode(bytes(data))

    def write(self, ident: int, register: Register, value: int) -> None:
        """Write ``value`` to ``register`` on motor ``ident`` and wait for the motor's answer."""
        if register.access is not Access.RW:
            raise ConfigError(f"{register.name} ({register.address}) is read-only")
        register.check(value)
        self.write_bytes(ident, register.address, register.encode(value), register.name)

    def write_bytes(self, ident: int, address: int, data: bytes, what: str = "") -> None:
        """Write raw ``data`` at ``address`` (a block of registers) and wait for the answer."""
        what = f"write of {what or 'data'} ({address}, {len(data)} bytes)"
        check_unstuffed(data, what)
        self._attempt(what, [ident], lambda: self._write_result(ident, address, data))

    def _write_result(self, ident: int, address: int, data: bytes) -> tuple[None, int, int]:
        result, error = self._handler.writeTxRx(self._port, ident, address, len(data), list(data))
        return None, result, error

    def reboot(self, ident: int) -> None:
        """Reboot motor ``ident`` (clears a hardware error; torque comes back off)."""
        self._attempt(f"reboot of ID {ident}", [ident],
                      lambda: (None, *self._handler.reboot(self._port, ident)))

    def configure_indirect(self, ident: int) -> None:
        """Map the per-period blocks (:data:`STATE_LAYOUT`, :data:`GOAL_LAYOUT`) with the Indirect Addresses."""
        self.write_bytes(ident, INDIRECT_ADDRESS_1, indirect_table(), "Indirect Address 1..24")

    # -- both motors, once per period ------------------------------------------------
    def uses_fast_read(self, ids: Sequence[int]) -> bool:
        """Whether :meth:`sync_read_state` uses Fast Sync Read for ``ids`` (see ``fast``)."""
        if self.fast is not None:
            return self.fast
        sdk_has_it = self._sdk is not None and hasattr(self._sdk.GroupSyncRead, "fastSyncRead")
        return sdk_has_it and all(self._firmware.get(i, 0) >= FAST_SYNC_READ_FIRMWARE for i in ids)

    def sync_read_state(self, ids: Sequence[int]) -> dict[int, MotorState]:
        """One (Fast) Sync Read of the state block of every motor in ``ids``."""
        key = tuple(ids)
        fast = self.uses_fast_read(key)

        def once() -> tuple[dict[int, MotorState] | None, int, int]:
            reader = self._reader(key)
            result = reader.fastSyncRead() if fast else reader.txRxPacket()
            if result != Result.SUCCESS:
                return None, result, 0
            states = {}
            for ident in key:
                if not reader.isAvailable(ident, STATE_ADDRESS, STATE_BYTES):
                    return None, Result.RX_CORRUPT, 0
                states[ident] = MotorState.from_block(ident, bytes(reader.data_dict[ident]))
            return states, result, 0

        states = self._attempt("sync read of the motors' state", key, once, replies=1 if fast else len(key))
        assert states is not None
        return states

    def sync_write_goals(self, goals: Mapping[int, Goal]) -> None:
        """One Sync Write of goal current, profile velocity and goal position (no answer comes back)."""
        payload = {ident: goal.encode() for ident, goal in goals.items()}
        for ident, data in payload.items():
            check_unstuffed(bytes([ident]) + data, f"sync write of goals for ID {ident}")

        def once() -> tuple[None, int, int]:
            writer = self._sdk.GroupSyncWrite(self._port, self._handler, GOAL_ADDRESS, GOAL_BYTES)
            for ident, data in payload.items():
                writer.addParam(ident, list(data))
            return None, writer.txPacket(), 0

        self._attempt("sync write of the motors' goals", list(goals), once, replies=0)

    # -- counters --------------------------------------------------------------------
    @property
    def stats(self) -> BusStats:
        with self._lock:
            return BusStats(**self._counts)

    # -- internals -------------------------------------------------------------------
    def _reader(self, ids: tuple[int, ...]) -> Any:
        reader = self._readers.get(ids)
        if reader is None:
            reader = self._sdk.GroupSyncRead(self._port, self._handler, STATE_ADDRESS, STATE_BYTES)
            for ident in ids:
                reader.addParam(ident)
            self._readers[ids] = reader
        return reader

    def _require_open(self) -> None:
        if self._port is None:
            raise CommunicationError("the bus is not open", device="motor bus", port=self.port)

    def _device(self, ids: Sequence[int]) -> str:
        names = [self.names.get(i, f"motor ID {i}") for i in ids]
        return " and ".join(names) if names else "motor bus"

    def _count_packets(self, sent: int, received: int) -> None:
        self._counts["instruction_packets"] += sent
        self._counts["status_packets"] += received

    def _attempt(self, what: str, ids: Sequence[int], call: Callable[[], Any], *, retries: int | None = None,
                 replies: int = 1) -> Any:
        """Run ``call`` (returning (value, result, error)) until it succeeds, at most 1 + retries times.

        A result other than success is retried; an error number in the status packet
        raises :class:`DeviceFaultError` at once; a failing port raises
        :class:`CommunicationError` at once.
        """
        tries = 1 + (self.retries if retries is None else retries)
        last = Result.SUCCESS
        with self._lock:
            self._require_open()
            for attempt in range(tries):
                if attempt:
                    self._counts["retries"] += 1
                try:
                    value, result, error = call()
                except PORT_ERRORS as exc:
                    self._recover()
                    self._counts["failures"] += 1
                    raise CommunicationError(f"{what}: the port failed: {_reason(exc)}", device=self._device(ids),
                                             port=self.port) from exc
                except BaseException:  # KeyboardInterrupt mid-transaction: leave the port usable
                    self._recover()
                    raise
                self._count_packets(1, replies if result == Result.SUCCESS else 0)
                if result == Result.SUCCESS:
                    number = error & ~ALERT_BIT
                    if number:
                        self._counts["failures"] += 1
                        raise DeviceFaultError(f"{what} refused: {describe_error(error)}",
                                               device=self._device(ids), bits=(describe_error(number),))
                    if error & ALERT_BIT:
                        log.debug("%s: %s", self._device(ids), describe_error(error))
                    return value
                last = Result(result) if result in Result._value2member_map_ else result
                if result == Result.RX_TIMEOUT:
                    self._counts["timeouts"] += 1
                elif result == Result.RX_CORRUPT:
                    self._counts["corrupt"] += 1
                log.debug("%s, try %d of %d: %s", what, attempt + 1, tries, result_words(result))
            self._counts["failures"] += 1
        raise CommunicationError(f"{what}: {result_words(last)} ({tries} tries)", device=self._device(ids),
                                 port=self.port)

    def _recover(self) -> None:
        port = self._port
        if port is None:
            return
        port.is_using = False
        with contextlib.suppress(*PORT_ERRORS):
            port.clearPort()


def _latency_port(sdk: Any, name: str, latency_ms: float) -> Any:
    """A dynamixel-sdk PortHandler with the adapter's latency in its timeouts, that waits for bytes instead of spinning.

    The SDK polls a non-blocking port in a loop until a status packet is complete or
    times out; :meth:`readPort` here waits up to :data:`READ_WAIT_S` for bytes when none
    are there (in ``select``, which also lets other threads, an emulator's say, run), so
    a read costs no CPU while the motors answer.
    """

    class LatencyPort(sdk.PortHandler):
        def setPacketTimeout(self, packet_length: int) -> None:
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * latency_ms + 2.0

        def readPort(self, length: int) -> bytes:
            data = self.ser.read(length)
            if not data and length > 0:
                select.select([self.ser.fileno()], [], [], READ_WAIT_S)
                data = self.ser.read(length)
            return bytes(data)

    return LatencyPort(name)


def _reason(exc: BaseException) -> str:
    text = str(exc).strip()
    return text or type(exc).__name__


def model_check(info: MotorInfo, expected: int, name: str, port: str) -> None:
    """Raise :class:`ConfigError` if a pinged motor is not the configured model."""
    if info.model_number != expected:
        raise ConfigError(
            f"expected the {name} (ID {info.ident}) to be a {MODEL_NAMES.get(expected, expected)} "
            f"(model {expected}), found {info.model} (model {info.model_number}) on {port}",
            key=f"{name.split()[0]}.model_number")


__all__ = ["BROADCAST_ID", "CONTROL_TABLE", "DynamixelBus", "Goal", "HardwareError", "MotorInfo", "MotorState",
           "OperatingMode", "Register", "Result"]
