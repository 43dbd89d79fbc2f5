"""``vfopt hw``: find, check, calibrate and jog the hand's motors.

Every subcommand works on the configured hand (``--hardware FILE``, default
``hardware/vf_hand.toml``) or, with ``--emulated``, on the emulated rig
(:mod:`vfopt.hardware.emulator.rig`) over pseudo-terminals:

- ``scan``: broadcast pings over baud rates; ID, model, firmware of every motor found
  (exit 1 if none);
- ``check``: the motors' settings and joint ranges, the :func:`~vfopt.backends.check_hand`
  conformance check, and a friction toggle through {high, low}, {high, high}, {low, high}
  (exit 1 if any fails);
- ``calibrate``: torque off, then for each finger and each angle asks for the pose (one
  line of stdin each: Enter for the angle asked, or the angle the finger is really at),
  reads the motor, fits :meth:`FingerCalibration.fit` and writes the ``[calibration]``
  tables of the file (with ``--emulated``, only if ``--hardware`` names a file);
- ``jog``: one small position move of one finger (at most :data:`MAX_JOG_DEG`), the other
  squeezing or holding, both surfaces high.

Exit codes: 0 success, 1 the hand failed the task, 2 bad input or no hand at the port
(one line on stderr).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vfopt.backend_registry import load_config, open_or_explain
from vfopt.commands.common import EXIT_FAILED, EXIT_OK
from vfopt.commands.options import Number
from vfopt.errors import CommunicationError, ConfigError

if TYPE_CHECKING:
    from vfopt.hardware.config import HandConfig
    from vfopt.hardware.emulator.rig import EmulatedRig
    from vfopt.hardware.hand import HardwareHand
    from vfopt.problem import Problem
    from vfopt.sim import CameraSettings, Faults

log = logging.getLogger(__name__)

MAX_JOG_DEG = 10.0
CALIBRATION_ANGLES_DEG = (60.0, 90.0, 120.0)
EMULATED_DRIFT_TICKS = 20.0
"""How far the emulated rig's true calibration is from the file's, so ``calibrate --emulated`` has something to find."""
STEP_S = 1.0 / 30.0


def register(commands: argparse._SubParsersAction) -> None:
    hw = commands.add_parser("hw", help="the real (or emulated) hand: scan, check, calibrate, jog")
    sub = hw.add_subparsers(dest="hw_command", required=True, parser_class=type(hw))

    scan = sub.add_parser("scan", help="find the motors: IDs, models and firmware over baud rates")
    _hand_arguments(scan)
    scan.add_argument("--port", help="serial port to scan (default: the configuration's motor port)")
    scan.add_argument("--baud", default=None, metavar="LIST",
                      help="baud rates, comma-separated, or 'all' (default: the configured one, 57600 and 1000000)")
    scan.add_argument("--ids", default="0-252", metavar="RANGE", help="IDs to report, e.g. 1-30 (default 0-252)")
    scan.set_defaults(handler=scan_command)

    check = sub.add_parser("check", help="settings, limits, the Hand conformance check and a friction toggle")
    _hand_arguments(check)
    check.set_defaults(handler=check_command)

    calibrate = sub.add_parser("calibrate", help="fit finger angle <-> motor ticks from poses; write the TOML")
    _hand_arguments(calibrate)
    calibrate.add_argument("--finger", choices=("left", "right", "both"), default="both")
    calibrate.add_argument("--angles-deg", default=",".join(f"{a:g}" for a in CALIBRATION_ANGLES_DEG),
                           metavar="LIST", help="finger angles to measure at (default 60,90,120)")
    calibrate.add_argument("--dry-run", action="store_true", help="fit and print, write nothing")
    calibrate.set_defaults(handler=calibrate_command)

    jog = sub.add_parser("jog", help=f"move one finger a little (at most {MAX_JOG_DEG:g} deg)")
    _hand_arguments(jog)
    jog.add_argument("--finger", choices=("left", "right"), required=True)
    jog.add_argument("--deg", type=Number(-MAX_JOG_DEG, MAX_JOG_DEG, unit="deg"), required=True,
                     help=f"how far (+ opens the finger; at most {MAX_JOG_DEG:g} deg either way)")
    jog.add_argument("--other", choices=("squeeze", "hold"), default="squeeze",
                     help="what the other finger does (default: squeeze the object)")
    jog.set_defaults(handler=jog_command)


def _hand_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hardware", metavar="FILE", help="the hand's configuration (default hardware/vf_hand.toml)")
    parser.add_argument("--emulated", action="store_true", help="use the emulated rig instead of the hand")


# ---------------------------------------------------------------------------------------
# Building hands
# ---------------------------------------------------------------------------------------


def bench_problem() -> Problem:
    """What the emulated rig holds for the ``hw`` commands: the 2.5 cm cube at (7 cm, 7 cm, 0 deg)."""
    from vfopt.model.state import FingerState
    from vfopt.problem import Problem

    start = FingerState(0.07, 0.07, 0)
    return Problem(start=start, goal=start, name="bench")


def emulated_hand(problem: Problem, config: HandConfig | None, *, faults: Faults | None = None,
                  camera: CameraSettings | None = None, seed: int = 0, drift_ticks: float = 0.0,
                  **options: Any) -> HardwareHand:
    """An emulated hand over ``problem``'s plant, answering as the hand of ``config`` (or the defaults)."""
    from vfopt.hardware.emulator.rig import make_emulated_hand

    true_calibration = None
    if drift_ticks:
        from vfopt.hardware.config import HandConfig

        true_calibration = _drifted(config or HandConfig(), drift_ticks)
    return make_emulated_hand(problem, faults, camera, config=config, seed=seed,
                              true_calibration=true_calibration, **options)


def _drifted(config: HandConfig, ticks: float) -> Any:
    from dataclasses import replace

    cal = config.calibration
    return replace(cal, left=replace(cal.left, offset_ticks=cal.left.offset_ticks + ticks),
                   right=replace(cal.right, offset_ticks=cal.right.offset_ticks + ticks))


def _hand_for(args: argparse.Namespace, *, drift_ticks: float = 0.0, **options: Any) -> HardwareHand:
    if args.emulated:
        config = load_config(args.hardware, required=False)
        return emulated_hand(bench_problem(), config, faults=_ideal(), drift_ticks=drift_ticks, **options)
    from vfopt.hardware.hand import HardwareHand

    config = load_config(args.hardware, required=True)
    assert config is not None
    return HardwareHand(config, **options)


def _ideal() -> Faults:
    from vfopt.sim import Faults

    return Faults.none()


# ---------------------------------------------------------------------------------------
# scan
# ---------------------------------------------------------------------------------------


def scan_command(args: argparse.Namespace) -> int:
    from vfopt.hardware import dynamixel as dxl

    ids = _parse_ids(args.ids)
    config = load_config(args.hardware, required=False) if args.emulated else _optional_config(args.hardware)
    rig = None
    if args.emulated:
        from vfopt.hardware.emulator.rig import EmulatedRig

        rig = EmulatedRig(bench_problem(), _ideal(), config=config)
        port: str = rig.start().motor_port
    else:
        named = args.port or (config.motor_port if config is not None else None)
        if named is None:
            raise ConfigError("expected --port or a configuration file naming the motor port", source="--port")
        port = str(named)
    configured = (config.motor_baud if config is not None else (rig.config.motor_baud if rig else 57600))
    bauds = _parse_bauds(args.baud, configured)
    names = {}
    for source in (config, rig.config if rig is not None else None):
        if source is not None:
            names = {source.left.id: "the left motor", source.right.id: "the right motor"}
            break
    try:
        bus = dxl.DynamixelBus(port, bauds[0])
        try:
            bus.open()
        except CommunicationError as exc:
            raise ConfigError(f"{exc} (is the motors' USB adapter plugged in?)") from None
        with bus:
            print(f"scanning {port} at {', '.join(map(str, bauds))} baud for IDs {args.ids}")
            found = bus.scan(ids, bauds)
    finally:
        if rig is not None:
            rig.stop()
    for info in found:
        role = names.get(info.ident, "")
        print(f"  ID {info.ident:3d}  {info.model} (model {info.model_number})  firmware {info.firmware_version}"
              f"  at {info.baud} baud" + (f"  ({role} in the configuration)" if role else ""))
    print(f"found {len(found)} motor{'s' if len(found) != 1 else ''}")
    return EXIT_OK if found else EXIT_FAILED


def _optional_config(path: str | None) -> HandConfig | None:
    from vfopt.hardware.config import DEFAULT_CONFIG_PATH

    if path is None and not DEFAULT_CONFIG_PATH.is_file():
        return None
    return load_config(path, required=True)


def _parse_ids(text: str) -> set[int]:
    ids: set[int] = set()
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ConfigError(f"expected IDs like 1-30 or 20,21, found {text!r}", source="--ids") from None
        if not 0 <= first <= last <= 252:
            raise ConfigError(f"expected IDs within 0-252, found {part!r}", source="--ids")
        ids.update(range(first, last + 1))
    return ids


def _parse_bauds(text: str | None, configured: int) -> list[int]:
    from vfopt.hardware.dynamixel import SCAN_BAUDS

    if text is None:
        wanted = [configured, 57600, 1_000_000]
    elif text.strip() == "all":
        wanted = [configured, *SCAN_BAUDS]
    else:
        try:
            wanted = [int(part) for part in text.split(",")]
        except ValueError:
            raise ConfigError(f"expected baud rates like 57600,1000000 or 'all', found {text!r}",
                              source="--baud") from None
        unknown = [b for b in wanted if b not in SCAN_BAUDS]
        if unknown:
            raise ConfigError(f"expected baud rates among {', '.join(map(str, SCAN_BAUDS))}, found {unknown[0]}",
                              source="--baud")
    return list(dict.fromkeys(wanted))


# ---------------------------------------------------------------------------------------
# check
# ---------------------------------------------------------------------------------------


def check_command(args: argparse.Namespace) -> int:
    from vfopt.backends import check_hand

    results: list[tuple[bool, str]] = []
    hand = _hand_for(args)
    open_or_explain(hand)
    with hand:
        results += _settings(hand)
        hand.reset(0)
        results += _friction_toggle(hand)
    failures = check_hand(lambda: _hand_for(args), seed=0)
    results.append((not failures, "Hand conformance (vfopt.backends.check_hand)" + (
        "" if not failures else ": " + "; ".join(failures))))
    for ok, text in results:
        print(f"{'ok  ' if ok else 'FAIL'}  {text}")
    failed = sum(1 for ok, _ in results if not ok)
    print(f"{hand.name} hand: {len(results) - failed} of {len(results)} checks passed")
    return EXIT_OK if not failed else EXIT_FAILED


def _settings(hand: HardwareHand) -> list[tuple[bool, str]]:
    from vfopt.backends import Finger
    from vfopt.hardware import dynamixel as dxl

    out = []
    bus, cfg = hand.bus, hand.config
    want_watchdog = cfg.watchdog_ms // 20
    for finger in Finger:
        ident = cfg.motor(finger).id
        name = f"{finger.value} motor (ID {ident})"
        info = bus.ping(ident)
        out.append((info.model_number == cfg.motor(finger).model_number,
                    f"{name}: {info.model}, firmware {info.firmware_version}"))
        mode = bus.read(ident, dxl.OPERATING_MODE)
        out.append((mode == dxl.OperatingMode.CURRENT_BASED_POSITION, f"{name}: operating mode {mode} "
                                                                      "(5: current-based position)"))
        limit = bus.read(ident, dxl.CURRENT_LIMIT) * dxl.CURRENT_UNIT_A
        out.append((abs(limit - cfg.current_limit_a) <= dxl.CURRENT_UNIT_A,
                    f"{name}: current limit {limit:.3f} A (configured {cfg.current_limit_a:g} A)"))
        watchdog = bus.read(ident, dxl.BUS_WATCHDOG)
        out.append((watchdog == want_watchdog, f"{name}: bus watchdog {watchdog * 20} ms "
                                               f"(configured {cfg.watchdog_ms} ms)"))
        torque = bus.read(ident, dxl.TORQUE_ENABLE)
        out.append((torque == 1, f"{name}: torque {'on' if torque else 'off'}"))
        ticks = bus.read(ident, dxl.PRESENT_POSITION)
        theta = math.degrees(cfg.calibration.finger(finger).theta_rad(ticks))
        low, high = cfg.left_range_deg if finger is Finger.LEFT else cfg.right_range_deg
        out.append((low <= theta <= high, f"{finger.value} finger at {theta:.1f} deg ({ticks} ticks), "
                                          f"joint range {low:g} to {high:g} deg"))
    return out


def _friction_toggle(hand: HardwareHand) -> list[tuple[bool, str]]:
    from vfopt.backends import Command
    from vfopt.model.state import Friction

    out = []
    high, low = Friction.HIGH, Friction.LOW
    for target in ((high, low), (high, high), (low, high), (high, high)):
        obs = hand.step(Command(*target), STEP_S)
        waited = STEP_S
        while obs.friction != target and obs.fault is None and waited < 5.0:
            obs = hand.step(Command(*target), STEP_S)
            waited += STEP_S
        reported = hand.friction.query()
        words = f"{{{target[0].value}, {target[1].value}}}"
        ok = obs.friction == target and reported == target and obs.fault is None
        detail = obs.message if obs.fault is not None else f"in force after {waited:.2f} s"
        out.append((ok, f"friction {words}: acknowledged, {detail}"))
    return out


# ---------------------------------------------------------------------------------------
# calibrate
# ---------------------------------------------------------------------------------------


def calibrate_command(args: argparse.Namespace, *, read_line: Callable[[], str] | None = None) -> int:
    from vfopt.backends import Finger
    from vfopt.hardware import dynamixel as dxl
    from vfopt.hardware.calibration import FingerCalibration
    from vfopt.hardware.config import DEFAULT_CONFIG_PATH, write_calibration

    angles = _parse_angles(args.angles_deg)
    fingers = list(Finger) if args.finger == "both" else [Finger(args.finger)]
    target = None if args.dry_run or (args.emulated and args.hardware is None) else Path(
        args.hardware or DEFAULT_CONFIG_PATH)
    hand = _hand_for(args, drift_ticks=EMULATED_DRIFT_TICKS)
    read = read_line or _stdin_line
    rig: EmulatedRig | None = getattr(hand, "rig", None)
    open_or_explain(hand)
    fits: dict[Finger, tuple[FingerCalibration, float]] = {}
    with hand:
        bus, cfg = hand.bus, hand.config
        for finger in Finger:
            bus.write(cfg.motor(finger).id, dxl.TORQUE_ENABLE, 0)
        print("torque is off on both motors: move the fingers by hand (take the object out)")
        for finger in fingers:
            ident = cfg.motor(finger).id
            thetas, ticks = [], []
            for angle in angles:
                if rig is not None:
                    rig.place_finger(finger, math.radians(angle))  # the emulated person puts it there
                line = _ask(read, f"put the {finger.value} finger at {angle:g} deg and press Enter "
                                  "(or type the angle it is at): ")
                measured = angle if not line.strip() else _angle(line)
                n = bus.read(ident, dxl.PRESENT_POSITION)
                thetas.append(math.radians(measured))
                ticks.append(float(n))
                print(f"  {finger.value} {measured:g} deg: {n} ticks")
            if rig is not None:
                rig.place_finger(finger, None)
            fits[finger] = FingerCalibration.fit(thetas, ticks)
    calibration = cfg.calibration
    for finger, (fit, rms) in fits.items():
        old = cfg.calibration.finger(finger)
        calibration = calibration.with_finger(finger, fit)
        print(f"{finger.value}: offset {fit.offset_ticks:.1f} ticks, {fit.ticks_per_deg:.4f} ticks/deg, "
              f"rms {math.degrees(rms):.3f} deg (was {old.offset_ticks:.1f} ticks, {old.ticks_per_deg:.4f} ticks/deg)")
    if target is None:
        print("nothing written (" + ("--dry-run" if args.dry_run else "--emulated without --hardware FILE") + ")")
        return EXIT_OK
    write_calibration(target, calibration, rms_rad={f: rms for f, (_, rms) in fits.items()})
    print(f"wrote the [calibration] tables of {target}")
    return EXIT_OK


def _parse_angles(text: str) -> list[float]:
    try:
        angles = [float(part) for part in text.split(",")]
    except ValueError:
        raise ConfigError(f"expected angles like 60,90,120 (deg), found {text!r}", source="--angles-deg") from None
    if len(angles) < 2 or len(set(angles)) < 2:
        raise ConfigError(f"expected at least two different angles, found {text!r}", source="--angles-deg")
    return angles


def _stdin_line() -> str:
    line = sys.stdin.readline()
    if not line:
        raise ConfigError("calibration stopped: stdin closed before every pose was confirmed", source="stdin")
    return line


def _ask(read: Callable[[], str], prompt: str) -> str:
    print(prompt, end="", flush=True)
    line = read()
    print()
    return line


def _angle(line: str) -> float:
    try:
        value = float(line.strip())
    except ValueError:
        raise ConfigError(f"expected an angle in degrees or an empty line, found {line.strip()!r}",
                          source="stdin") from None
    if not (math.isfinite(value) and 0.0 <= value <= 180.0):
        raise ConfigError(f"expected an angle from 0 to 180 deg, found {value:g}", source="stdin")
    return value


# ---------------------------------------------------------------------------------------
# jog
# ---------------------------------------------------------------------------------------


def jog_command(args: argparse.Namespace) -> int:
    from vfopt.backends import Command, Finger, FingerCommand

    if not (math.isfinite(args.deg) and 0 < abs(args.deg) <= MAX_JOG_DEG):
        raise ConfigError(f"expected a jog of 0 to {MAX_JOG_DEG:g} deg either way, found {args.deg:g}",
                          source="--deg")
    finger = Finger(args.finger)
    hand = _hand_for(args)
    open_or_explain(hand)
    with hand:
        obs = hand.reset(0)
        start = obs.theta(finger)
        target = start + math.radians(args.deg)
        other = FingerCommand.squeeze() if args.other == "squeeze" else FingerCommand.hold()
        move = FingerCommand.position(target)
        command = Command(left=move, right=other) if finger is Finger.LEFT else Command(left=other, right=move)
        steps = 0
        while steps < 90:
            obs = hand.step(command, STEP_S)
            steps += 1
            if obs.fault is not None or (steps > 3 and not obs.moving(finger)):
                break
        obs = hand.step(Command(), STEP_S)
    moved = math.degrees(obs.theta(finger) - start)
    print(f"{finger.value} finger: {math.degrees(start):.2f} -> {math.degrees(obs.theta(finger)):.2f} deg "
          f"(asked {args.deg:+g}, moved {moved:+.2f} deg in {steps * STEP_S:.2f} s)")
    if obs.fault is not None:
        print(f"  {obs.fault.value}: {obs.message}")
        return EXIT_FAILED
    return EXIT_OK
