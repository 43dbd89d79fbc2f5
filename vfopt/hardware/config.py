"""The hand's hardware configuration: ``hardware/vf_hand.toml`` and its loader.

The file (documented key by key in itself and in ``hardware/README.md``) has the unit in
every key name (``profile_speed_deg_s``, ``squeeze_a``, ``watchdog_ms``, ``switch_s``);
:func:`load_hand_config` converts it once to SI (rad, rad/s) and checks every value.
Every bad input raises :class:`ConfigError` (an unknown key :class:`UnknownNameError`,
with a suggestion) whose one-line message names the file and the dotted key and says
what was expected and what was found. The ports, the motor IDs and the calibration have
no defaults: a wrong one drives a real finger to the wrong place.

:func:`write_calibration` rewrites only the ``[calibration.left]`` and
``[calibration.right]`` tables (``vfopt hw calibrate``), keeping every other line,
comments included, as it was. :mod:`tomllib` reads but does not write TOML; the
writer here edits the few lines of those two tables in place, which is all it needs.
"""

from __future__ import annotations

import math
import os
import re
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vfopt.backends import HOLD_CURRENT_A, POSITION_CURRENT_A, SQUEEZE_CURRENT_A, Finger
from vfopt.errors import ConfigError
from vfopt.hardware.calibration import DEFAULT_CALIBRATION, FingerCalibration, HandCalibration
from vfopt.tomlio import TomlTable, describe_value, read_toml

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_CONFIG_PATH = Path("hardware/vf_hand.toml")
"""Where the CLI looks when no ``--hardware FILE`` is given (relative to the working directory)."""

XM430_W350 = 1020
"""Model number of the XM430-W350 (REFERENCE.md section 7)."""
MOTOR_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
"""Baud rates an XM430 can be set to that dynamixel-sdk also opens (the motor's 4.5 Mbps is beyond the SDK)."""
FRICTION_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 250000, 500000, 1_000_000, 2_000_000)
"""Rates an Arduino's USB serial link runs at reliably."""
MAX_CURRENT_A = 1193 * 2.69e-3
"""The XM430-W350's largest Current Limit: 1193 units of 2.69 mA (3.21 A)."""
WATCHDOG_STEP_MS = 20
"""Bus Watchdog unit on the motor; the register holds 1 to 127 steps (0: off)."""
MAX_WATCHDOG_MS = 127 * WATCHDOG_STEP_MS
MAX_POSITION_TICKS = 1_048_575
"""Goal Position range of current-based position mode (operating mode 5): +-256 revolutions."""


@dataclass(frozen=True, slots=True)
class MotorConfig:
    """One finger motor on the bus: its ID and the model number ``ping`` must report."""

    id: int
    model_number: int = XM430_W350


@dataclass(frozen=True, slots=True)
class HandConfig:
    """Everything the hardware drivers need to know about this hand (SI units).

    Parameters
    ----------
    motor_port, motor_baud
        The motors' serial port (the udev rule's ``/dev/vf-hand-motors``) and baud rate.
    left, right
        The finger motors.
    friction_port, friction_baud
        The friction-servo microcontroller's port and baud rate.
    friction_switch_s
        How long the host waits for the servos after an acknowledged switch.
    calibration
        Finger angle <-> ticks of both fingers.
    squeeze_current_a, hold_current_a, position_current_a
        The torque finger's squeeze, a holding finger's current limit, the position
        finger's current limit.
    current_limit_a
        The motors' Current Limit register (EEPROM), at least every current above.
    left_range_deg, right_range_deg
        Joint limits the driver enforces, (min, max) in degrees.
    profile_speed_rad_s
        Finger speed of a position move whose command gives none.
    watchdog_ms
        The motors' Bus Watchdog (a multiple of 20 ms; 0 = off).
    camera_index
        OpenCV ``VideoCapture`` index, or a device path or URL.
    camera_file
        The camera calibration file (:func:`vfopt.hardware.camera_calibration.load_camera_calibration`), or None.
    source
        The file this configuration was loaded from (None when built in code).

    Values are checked on construction; a :class:`ConfigError` names the file's key.
    """

    motor_port: str = "/dev/vf-hand-motors"
    motor_baud: int = 1_000_000
    left: MotorConfig = field(default_factory=lambda: MotorConfig(20))
    right: MotorConfig = field(default_factory=lambda: MotorConfig(21))
    friction_port: str = "/dev/vf-hand-friction"
    friction_baud: int = 115200
    friction_switch_s: float = 0.5
    calibration: HandCalibration = DEFAULT_CALIBRATION
    squeeze_current_a: float = SQUEEZE_CURRENT_A
    hold_current_a: float = HOLD_CURRENT_A
    position_current_a: float = POSITION_CURRENT_A
    current_limit_a: float = 1.5
    left_range_deg: tuple[float, float] = (42.5, 142.5)
    right_range_deg: tuple[float, float] = (37.5, 137.5)
    profile_speed_rad_s: float = 0.5
    watchdog_ms: int = 100
    camera_index: int | str = 0
    camera_file: Path | None = None
    source: Path | None = None

    def __post_init__(self) -> None:
        for key, port in (("motors.port", self.motor_port), ("friction.port", self.friction_port)):
            if not isinstance(port, str) or not port.strip():
                raise ConfigError(f"expected a serial port path, found {port!r}", key=key)
        if self.motor_port == self.friction_port:
            raise ConfigError(
                f"expected the friction servos on another port than the motors, found both on {self.motor_port!r}",
                key="friction.port",
            )
        _one_of(self.motor_baud, MOTOR_BAUDS, "motors.baud")
        _one_of(self.friction_baud, FRICTION_BAUDS, "friction.baud")
        for which, motor in (("left", self.left), ("right", self.right)):
            if not _integer(motor.id) or not 0 <= motor.id <= 252:
                raise ConfigError(f"expected an ID from 0 to 252, found {motor.id!r}", key=f"motors.{which}.id")
            if not _integer(motor.model_number) or not 0 <= motor.model_number <= 65535:
                raise ConfigError(
                    f"expected a model number from 0 to 65535, found {motor.model_number!r}",
                    key=f"motors.{which}.model_number",
                )
        if self.left.id == self.right.id:
            raise ConfigError(f"expected two different motor IDs, found both {self.left.id}", key="motors.right.id")
        _number(self.friction_switch_s, "friction.switch_s", "s", minimum=0.0, maximum=10.0)
        currents = {
            "currents.squeeze_a": self.squeeze_current_a,
            "currents.hold_a": self.hold_current_a,
            "currents.position_a": self.position_current_a,
        }
        _number(self.current_limit_a, "currents.limit_a", "A", minimum=0.0, maximum=MAX_CURRENT_A, open_low=True)
        for key, value in currents.items():
            _number(value, key, "A", minimum=0.0, maximum=MAX_CURRENT_A, open_low=True)
            if value > self.current_limit_a:
                raise ConfigError(
                    f"expected at most currents.limit_a = {self.current_limit_a:g} A (the motors' Current Limit), "
                    f"found {value:g}",
                    key=key,
                )
        for which, (low, high) in (("left", self.left_range_deg), ("right", self.right_range_deg)):
            key = f"joints.{which}_range_deg"
            _number(low, key, "deg", minimum=0.0, maximum=180.0)
            _number(high, key, "deg", minimum=0.0, maximum=180.0)
            if low >= high:
                raise ConfigError(f"expected [min, max] with min < max (deg), found [{low:g}, {high:g}]", key=key)
            cal = self.calibration.finger(Finger(which))
            for deg in (low, high):
                ticks = cal.ticks_exact(math.radians(deg))
                if abs(ticks) > MAX_POSITION_TICKS:
                    raise ConfigError(
                        f"expected the joint range to map within +-{MAX_POSITION_TICKS} ticks (operating mode 5), "
                        f"found {deg:g} deg at {ticks:.0f} ticks",
                        key=f"calibration.{which}.offset_ticks",
                    )
        _number(self.profile_speed_rad_s, "motors.profile_speed_deg_s", "rad/s", minimum=0.0, open_low=True)
        if not _integer(self.watchdog_ms) or not (
            0 <= self.watchdog_ms <= MAX_WATCHDOG_MS and self.watchdog_ms % WATCHDOG_STEP_MS == 0
        ):
            raise ConfigError(
                f"expected a multiple of {WATCHDOG_STEP_MS} from 0 to {MAX_WATCHDOG_MS} (ms; 0 = off), "
                f"found {self.watchdog_ms!r}",
                key="motors.watchdog_ms",
            )
        index = self.camera_index
        if not ((isinstance(index, int) and not isinstance(index, bool) and index >= 0)
                or (isinstance(index, str) and index.strip())):
            raise ConfigError(
                f"expected a VideoCapture index >= 0 or a device path or URL, found {index!r}", key="camera.index"
            )

    def motor(self, which: Finger) -> MotorConfig:
        return self.left if which is Finger.LEFT else self.right

    def range_rad(self, which: Finger) -> tuple[float, float]:
        """``which`` finger's joint limits in radians."""
        low, high = self.left_range_deg if which is Finger.LEFT else self.right_range_deg
        return math.radians(low), math.radians(high)


# ---------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------

_TOP_KEYS = ("motors", "currents", "joints", "friction", "camera", "calibration")
_MOTORS_KEYS = ("port", "baud", "profile_speed_deg_s", "watchdog_ms", "left", "right")
_MOTOR_KEYS = ("id", "model_number")
_CURRENT_KEYS = ("squeeze_a", "hold_a", "position_a", "limit_a")
_JOINT_KEYS = ("left_range_deg", "right_range_deg")
_FRICTION_KEYS = ("port", "baud", "switch_s")
_CAMERA_KEYS = ("index", "calibration_file")
_FINGERS = ("left", "right")
_FINGER_CAL_KEYS = ("offset_ticks", "ticks_per_deg", "fit_rms_deg")


def load_hand_config(path: str | os.PathLike[str]) -> HandConfig:
    """Read ``hardware/vf_hand.toml`` (or another hand's file) into a checked :class:`HandConfig`.

    A relative ``camera.calibration_file`` is relative to the configuration file's folder.

    Raises
    ------
    ConfigError
        For a missing or malformed file, an unknown key (:class:`UnknownNameError`), a
        missing port, motor ID or calibration, or a value of the wrong type or range;
        the message names the file and the key.
    """
    source = str(path)
    return hand_config_from_dict(read_toml(path, "a hand configuration (TOML)"), source)


def hand_config_from_dict(data: Mapping[str, Any], source: str = "<api>") -> HandConfig:
    """Build a :class:`HandConfig` from parsed TOML data (``source`` names it in errors)."""
    top = TomlTable(source, "", data)
    top.check_keys(_TOP_KEYS)

    motors = _required_table(top, "motors", "the finger motors' port and IDs")
    motors.check_keys(_MOTORS_KEYS)
    fields: dict[str, Any] = {
        "motor_port": _required_string(motors, "port", "a serial port path"),
        "motor_baud": motors.integer("baud", 1, default=_DEFAULT.motor_baud),
    }
    for which in _FINGERS:
        t = _required_table(motors, which, f"the {which} motor's id")
        t.check_keys(_MOTOR_KEYS)
        fields[which] = MotorConfig(t.integer("id", 0, 252), t.integer("model_number", 0, 65535, default=XM430_W350))
    speed = motors.number("profile_speed_deg_s", "deg/s", positive=True)
    if speed is not None:
        fields["profile_speed_rad_s"] = math.radians(speed)
    fields["watchdog_ms"] = motors.integer("watchdog_ms", 0, MAX_WATCHDOG_MS, default=_DEFAULT.watchdog_ms)

    currents = top.table("currents")
    if currents is not None:
        currents.check_keys(_CURRENT_KEYS)
        for key, name in (("squeeze_a", "squeeze_current_a"), ("hold_a", "hold_current_a"),
                          ("position_a", "position_current_a"), ("limit_a", "current_limit_a")):
            value = currents.number(key, "A", positive=True)
            if value is not None:
                fields[name] = value

    joints = top.table("joints")
    if joints is not None:
        joints.check_keys(_JOINT_KEYS)
        for which in _FINGERS:
            pair = joints.interval(f"{which}_range_deg", "deg")
            if pair is not None:
                fields[f"{which}_range_deg"] = pair

    friction = _required_table(top, "friction", "the friction servos' port")
    friction.check_keys(_FRICTION_KEYS)
    fields["friction_port"] = _required_string(friction, "port", "a serial port path")
    fields["friction_baud"] = friction.integer("baud", 1, default=_DEFAULT.friction_baud)
    switch = friction.number("switch_s", "s")
    if switch is not None:
        fields["friction_switch_s"] = switch

    camera = top.table("camera")
    if camera is not None:
        camera.check_keys(_CAMERA_KEYS)
        fields.update(_camera(camera))

    fields["calibration"] = _calibration(_required_table(top, "calibration", "the fingers' calibration"))
    fields["source"] = None if source.startswith("<") else Path(source)
    try:
        return HandConfig(**fields)
    except ConfigError as exc:  # a range or relation the types above cannot show: name the file
        raise ConfigError(str(exc).removeprefix(f"{exc.key}: ") if exc.key else str(exc),
                          source=source, key=exc.key) from None



def _required_table(t: TomlTable, name: str, what: str) -> TomlTable:
    sub = t.table(name)
    if sub is None:
        raise t.error(name, f"expected a [{t.dotted(name)}] table with {what}, found no such table")
    return sub


def _required_string(t: TomlTable, name: str, what: str) -> str:
    value = t.string(name)
    if value is None:
        raise t.error(name, f"expected {what}, found no such key")
    return value


def _camera(t: TomlTable) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "index" in t.data:
        index = t.data["index"]
        if isinstance(index, bool) or not isinstance(index, int | str):
            raise t.error("index", f"expected a VideoCapture index or a device path, found {describe_value(index)}")
        out["camera_index"] = index
    name = t.string("calibration_file")
    if name is not None:
        if not name.strip():
            raise t.error("calibration_file", "expected a file name, found an empty string (leave the key out: none)")
        path = Path(name)
        if not path.is_absolute() and not t.source.startswith("<"):
            path = Path(t.source).parent / path
        if not path.is_file():
            raise t.error("calibration_file", f"expected a camera calibration file, found no such file {str(path)!r}")
        out["camera_file"] = path
    return out


def _calibration(t: TomlTable) -> HandCalibration:
    t.check_keys(_FINGERS)
    fingers = []
    for which in _FINGERS:
        f = _required_table(t, which, "offset_ticks and ticks_per_deg")
        f.check_keys(_FINGER_CAL_KEYS)
        offset = f.number("offset_ticks", "ticks", required=True)
        slope = f.number("ticks_per_deg", "ticks/deg", required=True)
        assert offset is not None and slope is not None
        if slope == 0.0:
            raise f.error("ticks_per_deg", "expected a non-zero slope (ticks/deg), found 0")
        rms = f.number("fit_rms_deg", "deg")
        if rms is not None and rms < 0:
            raise f.error("fit_rms_deg", f"expected a number >= 0 (deg), found {rms:g}")
        fingers.append(FingerCalibration.from_degrees(offset, slope))
    return HandCalibration(*fingers)


def _one_of(value: object, allowed: tuple[int, ...], key: str) -> None:
    if not _integer(value) or value not in allowed:
        raise ConfigError(f"expected one of {', '.join(map(str, allowed))}, found {value!r}", key=key)


def _number(value: object, key: str, unit: str, *, minimum: float | None = None, maximum: float | None = None,
            open_low: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if open_low else value >= minimum  # type: ignore[operator]
    if ok and maximum is not None:
        ok = value <= maximum  # type: ignore[operator]
    if not ok:
        low = "" if minimum is None else f"{'>' if open_low else '>='} {minimum:g}"
        high = "" if maximum is None else f"<= {maximum:g}"
        bounds = " and ".join(b for b in (low, high) if b)
        raise ConfigError(f"expected a number {bounds} ({unit}), found {value!r}".replace("  ", " "), key=key)


def _integer(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


_DEFAULT = HandConfig()


# ---------------------------------------------------------------------------------------
# Writing the calibration
# ---------------------------------------------------------------------------------------


def write_calibration(
    path: str | os.PathLike[str],
    calibration: HandCalibration,
    *,
    rms_rad: Mapping[Finger, float] | None = None,
) -> None:
    """Rewrite the ``[calibration.left]`` and ``[calibration.right]`` tables of ``path`` only.

    Each table's ``offset_ticks`` and ``ticks_per_deg`` are replaced in place (a comment
    after a value stays), a missing key or table is added, and every other line of the
    file is kept byte for byte. ``rms_rad`` (from :meth:`FingerCalibration.fit`) is
    written as ``fit_rms_deg``; a finger without one loses a stale ``fit_rms_deg``. The
    new text is parsed back and checked before it replaces the file (atomically).

    Raises
    ------
    ConfigError
        If the file cannot be read or written, is not valid TOML, or keeps its
        calibration in a form this writer does not edit (an inline table, dotted keys).
    """
    source = str(path)
    path = Path(path)
    read_toml(path, "a hand configuration (TOML)")  # exists and parses: the errors name the file
    text = path.read_text(encoding="utf-8")
    wanted: dict[str, dict[str, str | None]] = {}
    for which in Finger:
        cal = calibration.finger(which)
        rms = None if rms_rad is None or which not in rms_rad else _toml_float(math.degrees(rms_rad[which]))
        wanted[which.value] = {
            "offset_ticks": _toml_float(cal.offset_ticks),
            "ticks_per_deg": _toml_float(cal.ticks_per_deg),
            "fit_rms_deg": rms,
        }
        text = _set_table(text, f"calibration.{which.value}", wanted[which.value])
    try:
        data = tomllib.loads(text)
        found = {name: data["calibration"][name] for name in wanted}
    except (tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"expected [calibration.left] and [calibration.right] as tables this writer can edit, found a layout "
            f"it cannot ({exc}); write them as two [calibration.<finger>] tables",
            source=source,
            key="calibration",
        ) from None
    for name, values in wanted.items():
        for key, value in values.items():
            got = found[name].get(key)
            if (value is None and got is not None) or (value is not None and got != float(value)):
                raise ConfigError(
                    f"expected {key} = {value} after rewriting, found {got!r}: the table is written in a form this "
                    "writer does not edit; write it as a [calibration.<finger>] table",
                    source=source,
                    key=f"calibration.{name}.{key}",
                )
    _replace_file(path, text, source)


def _toml_float(x: float) -> str:
    """``x`` as a TOML float, to 10 significant digits (a tick is 1e-4 of a revolution)."""
    if not math.isfinite(x):
        raise ConfigError(f"expected a finite number, found {x!r}")
    text = f"{x:.10g}"
    return text if any(c in text for c in ".e") else text + ".0"


_HEADER = re.compile(r"^\s*\[\s*(?P<name>[A-Za-z0-9_\-]+(?:\s*\.\s*[A-Za-z0-9_\-]+)*)\s*\]\s*(?:#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


def _set_table(text: str, table: str, values: Mapping[str, str | None]) -> str:
    """``text`` with the keys of ``[table]`` set to ``values`` (None: the key's line removed)."""
    lines = text.splitlines(keepends=True)
    start = None
    for i, line in enumerate(lines):
        match = _HEADER.match(line)
        if match and re.sub(r"\s+", "", match["name"]) == table:
            start = i
            break
    if start is None:
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        block = [f"{key} = {value}\n" for key, value in values.items() if value is not None]
        return "".join([*lines, "\n", f"[{table}]\n", *block])
    end = start + 1
    while end < len(lines) and not _ANY_HEADER.match(lines[end]):
        end += 1
    body = lines[start + 1:end]
    for key, value in values.items():
        pattern = re.compile(
            rf"^(?P<lead>\s*){re.escape(key)}(?P<eq>\s*=\s*)(?P<value>[^#\r\n]*?)(?P<rest>\s*(?:#.*)?)$"
        )
        hit = next((j for j, line in enumerate(body) if pattern.match(line.rstrip("\r\n"))), None)
        if hit is not None:
            line = body[hit]
            newline = line[len(line.rstrip("\r\n")):]
            match = pattern.match(line.rstrip("\r\n"))
            assert match is not None
            if value is None:
                del body[hit]
            else:
                body[hit] = f"{match['lead']}{key}{match['eq']}{value}{match['rest']}{newline}"
        elif value is not None:
            last = max((j for j, line in enumerate(body) if line.strip() and not line.lstrip().startswith("#")),
                       default=-1)
            body.insert(last + 1, f"{key} = {value}\n")
    return "".join([*lines[:start + 1], *body, *lines[end:]])


def _replace_file(path: Path, text: str, source: str) -> None:
    try:
        mode = path.stat().st_mode & 0o7777
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
                handle.write(text)
            os.chmod(tmp, mode)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise ConfigError(f"expected a writable file, found {exc.strerror or exc}", source=source) from None
