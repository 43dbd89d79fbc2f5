"""hardware/vf_hand.toml: the shipped file, one-line errors naming file and key, the calibration writer."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from vfopt.backends import Finger
from vfopt.errors import ConfigError, UnknownNameError
from vfopt.hardware.calibration import DEFAULT_CALIBRATION, FingerCalibration, HandCalibration
from vfopt.hardware.config import (
    DEFAULT_CONFIG_PATH,
    HandConfig,
    MotorConfig,
    load_hand_config,
    write_calibration,
)

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / DEFAULT_CONFIG_PATH
TEXT = SHIPPED.read_text(encoding="utf-8")


def edited(tmp_path: Path, old: str, new: str, *, name: str = "hand.toml") -> Path:
    """The shipped file with the one line matching ``old`` (a regex) replaced by ``new``."""
    text, n = re.subn(old, new, TEXT, count=1, flags=re.MULTILINE)
    assert n == 1, old
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_shipped_file_holds_the_reference_hand() -> None:
    config = load_hand_config(SHIPPED)
    assert config.motor_port == "/dev/vf-hand-motors" and config.friction_port == "/dev/vf-hand-friction"
    assert config.motor_baud == 1_000_000 and config.friction_baud == 115200
    assert config.left == MotorConfig(20, 1020) and config.right == MotorConfig(21, 1020)
    assert (config.squeeze_current_a, config.hold_current_a, config.position_current_a) == (0.48, 0.32, 1.0)
    assert config.current_limit_a == 1.5
    assert config.left_range_deg == (42.5, 142.5) and config.right_range_deg == (37.5, 137.5)
    assert config.range_rad(Finger.RIGHT) == (math.radians(37.5), math.radians(137.5))
    assert config.profile_speed_rad_s == pytest.approx(0.5, abs=1e-6)
    assert config.watchdog_ms == 100 and config.friction_switch_s == 0.5
    assert config.camera_index == 0 and config.camera_file is None
    assert config.source == SHIPPED
    for which in Finger:
        got, want = config.calibration.finger(which), DEFAULT_CALIBRATION.finger(which)
        assert got.offset_ticks == want.offset_ticks
        assert got.ticks_per_rad == pytest.approx(want.ticks_per_rad, rel=1e-15)
    assert config.motor(Finger.LEFT) is config.left


def test_the_code_defaults_are_the_shipped_file() -> None:
    config = load_hand_config(SHIPPED)
    assert HandConfig(source=SHIPPED, profile_speed_rad_s=config.profile_speed_rad_s) == config


@pytest.mark.parametrize(
    ("old", "new", "key", "message"),
    [
        (r"^baud = 1000000 .*$", "baud = 12345", "motors.baud",
         "expected one of 9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000, found 12345"),
        (r"^baud = 1000000 .*$", 'baud = "fast"', "motors.baud", "expected an integer >= 1, found the string 'fast'"),
        (r"^id = 20 .*$", "id = 300", "motors.left.id", "expected an integer from 0 to 252, found 300"),
        (r"^id = 21$", "id = 20", "motors.right.id", "expected two different motor IDs, found both 20"),
        (r"^id = 20 .*$", "", "motors.left.id", "expected an integer from 0 to 252, found no such key"),
        (r"^watchdog_ms = 100 .*$", "watchdog_ms = 30", "motors.watchdog_ms",
         "expected a multiple of 20 from 0 to 2540 (ms; 0 = off), found 30"),
        (r"^profile_speed_deg_s = .*$", "profile_speed_deg_s = 0", "motors.profile_speed_deg_s",
         "expected a number > 0 (deg/s), found 0"),
        (r"^squeeze_a = .*$", "squeeze_a = 2.0", "currents.squeeze_a",
         "expected at most currents.limit_a = 1.5 A (the motors' Current Limit), found 2"),
        (r"^limit_a = .*$", "limit_a = 4.0", "currents.limit_a", "expected a number > 0 and <= 3.20917 (A), found 4.0"),
        (r"^hold_a = .*$", "hold_a = -0.1", "currents.hold_a", "expected a number > 0 (A), found -0.1"),
        (r"^left_range_deg = .*$", "left_range_deg = [142.5, 42.5]", "joints.left_range_deg",
         r"expected [min, max] with min < max (deg), found [142.5, 42.5]"),
        (r"^right_range_deg = .*$", "right_range_deg = [37.5, 200]", "joints.right_range_deg",
         "expected a number >= 0 and <= 180 (deg), found 200.0"),
        (r"^right_range_deg = .*$", "right_range_deg = 37.5", "joints.right_range_deg",
         "expected an array of two numbers [min, max] (deg), found 37.5"),
        (r'^port = "/dev/vf-hand-friction".*$', 'port = "/dev/vf-hand-motors"', "friction.port",
         "expected the friction servos on another port than the motors, found both on '/dev/vf-hand-motors'"),
        (r'^port = "/dev/vf-hand-motors".*$', "", "motors.port", "expected a serial port path, found no such key"),
        (r"^switch_s = .*$", "switch_s = -1", "friction.switch_s", "expected a number >= 0 and <= 10 (s), found -1.0"),
        (r"^baud = 115200 .*$", "baud = 115201", "friction.baud", "expected one of 9600, 19200, "),
        (r"^index = 0 .*$", "index = -1", "camera.index",
         "expected a VideoCapture index >= 0 or a device path or URL, found -1"),
        (r"^index = 0 .*$", "index = 1.5", "camera.index",
         "expected a VideoCapture index or a device path, found 1.5"),
        (r"^# calibration_file = .*$", 'calibration_file = "nowhere.toml"', "camera.calibration_file",
         "expected a camera calibration file, found no such file"),
        (r"^ticks_per_deg = 9.1$", "ticks_per_deg = 0", "calibration.left.ticks_per_deg",
         "expected a non-zero slope (ticks/deg), found 0"),
        (r"^offset_ticks = 2867.0$", "offset_ticks = 2e6", "calibration.right.offset_ticks",
         "expected the joint range to map within +-1048575 ticks (operating mode 5), found 37.5 deg at"),
        (r"^offset_ticks = 1229.0$", "", "calibration.left.offset_ticks",
         "expected a number (ticks), found no such key"),
        (r"^\[calibration.right\]$", "[calibration.middle]", "calibration.middle",
         "expected one of left, right in [calibration], found unknown key 'middle'"),
        (r"^\[friction\]$", "[friction_servos]", "friction_servos",
         "expected one of motors, currents, joints, friction, camera, calibration at the top level, found unknown "
         "key 'friction_servos'; did you mean 'friction'?"),
        (r"^squeeze_a = ", "squeeze_current_a = ", "currents.squeeze_current_a",
         "found unknown key 'squeeze_current_a'; did you mean 'squeeze_a'?"),
    ],
)
def test_every_bad_value_is_one_line_naming_the_file_and_the_key(
    tmp_path: Path, old: str, new: str, key: str, message: str
) -> None:
    path = edited(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_hand_config(path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: {key}: "), text
    assert message in text, text
    assert info.value.key == key and info.value.source == str(path)


def test_a_missing_section_or_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    path.write_text(TEXT.split("[calibration.left]")[0], encoding="utf-8")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: calibration: expected a [calibration] table with the "
                                                    "fingers' calibration, found no such table")):
        load_hand_config(path)
    with pytest.raises(ConfigError, match="no such file"):
        load_hand_config(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[motors\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="syntax error at line 1"):
        load_hand_config(tmp_path / "bad.toml")
    with pytest.raises(UnknownNameError):
        load_hand_config(edited(tmp_path, r"^\[joints\]$", "[joint]"))


def test_defaults_fill_what_is_left_out_and_a_camera_file_is_relative_to_the_config(tmp_path: Path) -> None:
    (tmp_path / "cam").mkdir()
    (tmp_path / "cam" / "c.toml").write_text("", encoding="utf-8")
    path = tmp_path / "hand.toml"
    path.write_text(
        '[motors]\nport = "/dev/ttyUSB0"\n[motors.left]\nid = 1\n[motors.right]\nid = 2\n'
        '[friction]\nport = "/dev/ttyACM0"\n[camera]\nindex = "/dev/video2"\ncalibration_file = "cam/c.toml"\n'
        "[calibration.left]\noffset_ticks = 0\nticks_per_deg = 10\n"
        "[calibration.right]\noffset_ticks = 4000\nticks_per_deg = -10\nfit_rms_deg = 0.3\n",
        encoding="utf-8",
    )
    config = load_hand_config(path)
    assert config.camera_index == "/dev/video2" and config.camera_file == tmp_path / "cam" / "c.toml"
    assert config.left.id == 1 and config.left.model_number == 1020 and config.motor_baud == 1_000_000
    assert config.calibration.right.ticks_per_deg == pytest.approx(-10.0)
    assert config.squeeze_current_a == 0.48 and config.watchdog_ms == 100


def test_a_config_built_in_code_is_checked_too() -> None:
    with pytest.raises(ConfigError, match=r"^motors.left.id: expected an ID from 0 to 252, found -1$"):
        HandConfig(left=MotorConfig(-1))
    with pytest.raises(ConfigError, match=r"^motors.baud: expected one of"):
        HandConfig(motor_baud=57601)
    assert HandConfig(motor_port="/dev/pts/3", friction_port="/dev/pts/4", motor_baud=57600).motor_baud == 57600


# -- the calibration writer ------------------------------------------------------------

NEW = HandCalibration(FingerCalibration.from_degrees(1200.5, 9.35), FingerCalibration.from_degrees(2900.25, -8.8))


def changed_lines(before: str, after: str) -> list[tuple[str, str]]:
    a, b = before.splitlines(), after.splitlines()
    assert len(a) == len(b)
    return [(x, y) for x, y in zip(a, b) if x != y]


def test_write_calibration_changes_only_the_calibration_values(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    path.write_text(TEXT, encoding="utf-8")
    write_calibration(path, NEW)
    after = path.read_text(encoding="utf-8")
    assert changed_lines(TEXT, after) == [
        ("offset_ticks = 1229.0", "offset_ticks = 1200.5"),
        ("ticks_per_deg = 9.1", "ticks_per_deg = 9.35"),
        ("offset_ticks = 2867.0", "offset_ticks = 2900.25"),
        ("ticks_per_deg = -9.1", "ticks_per_deg = -8.8"),
    ]
    loaded = load_hand_config(path).calibration
    for which in Finger:
        assert loaded.finger(which).offset_ticks == NEW.finger(which).offset_ticks
        assert loaded.finger(which).ticks_per_rad == pytest.approx(NEW.finger(which).ticks_per_rad, rel=1e-12)


def test_write_calibration_keeps_comments_records_the_fit_rms_and_drops_a_stale_one(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    text = TEXT.replace("offset_ticks = 1229.0", "offset_ticks   =  1229.0   # measured 2024-05-01")
    path.write_text(text, encoding="utf-8")
    write_calibration(path, NEW, rms_rad={Finger.LEFT: math.radians(0.25)})
    after = path.read_text(encoding="utf-8")
    assert "offset_ticks   =  1200.5   # measured 2024-05-01\n" in after
    left = after.split("[calibration.left]")[1].split("[calibration.right]")[0]
    assert "fit_rms_deg = 0.25\n" in left
    assert "fit_rms_deg" not in after.split("[calibration.right]")[1]
    write_calibration(path, DEFAULT_CALIBRATION)  # a calibration without a fit: no stale rms
    assert "fit_rms_deg" not in path.read_text(encoding="utf-8")
    assert path.read_text(encoding="utf-8") == text


def test_write_calibration_adds_missing_tables_and_refuses_a_layout_it_cannot_edit(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    head = TEXT.split("# Finger angle")[0]
    path.write_text(head.rstrip("\n"), encoding="utf-8")  # no calibration at all, no final newline
    write_calibration(path, NEW)
    assert load_hand_config(path).calibration.left.offset_ticks == 1200.5
    assert path.read_text(encoding="utf-8").startswith(head.rstrip("\n"))

    inline = head + "[calibration]\nleft = { offset_ticks = 1, ticks_per_deg = 2 }\n" \
                    "right = { offset_ticks = 3, ticks_per_deg = -2 }\n"
    path.write_text(inline, encoding="utf-8")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: calibration: expected \[calibration.left\]"):
        write_calibration(path, NEW)
    assert path.read_text(encoding="utf-8") == inline  # untouched
    with pytest.raises(ConfigError, match="no such file"):
        write_calibration(tmp_path / "none.toml", NEW)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hand.toml"]  # no temporary file left behind
