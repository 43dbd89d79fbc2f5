"""The fault sets and what each fault does (vfopt/sim/faults.py, plant.py, hand.py, camera.py)."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from vfopt.backends import Command, Finger, FingerCommand
from vfopt.cli import main
from vfopt.errors import ConfigError
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.state import Friction
from vfopt.problem import Problem, load_problem
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.sim.camera import SimCamera, Snapshot
from vfopt.sim.faults import GRIP_REFERENCE_D_M, RANGES, FaultPreset, fault_preset
from vfopt.vision import Camera, available

ROOT = Path(__file__).resolve().parents[2]
FIG5 = load_problem(ROOT / "problems" / "fig5.toml")
DT = 1.0 / 30.0
HL, LH, HH = (Friction.HIGH, Friction.LOW), (Friction.LOW, Friction.HIGH), (Friction.HIGH, Friction.HIGH)
IDEAL = Faults.none()
needs_cv2 = pytest.mark.skipif(available() is not None, reason=str(available()))


START = FingerState(0.09, 0.10, 0)


def problem(start: FingerState = START) -> Problem:
    return Problem(start, FingerState(0.12, 0.12, 0), model=KinematicModel(), true_model=KinematicModel())


def settle(hand: SimHand, friction: tuple[Friction, Friction]) -> None:
    """Command ``friction`` and wait until the servos are surely done (the slowest hardware switch is 0.8 s)."""
    hand.step(Command(*friction), 1.2)
    assert hand.true_state().friction == friction


def slide_left_open(hand: SimHand, degrees: float) -> None:
    """Open the left finger by ``degrees`` under {high, low}, the right squeezing: the object slides up the right."""
    theta = hand.true_state().left.theta_rad + hand.true_state().encoder_offset(Finger.LEFT)
    command = Command(*HL, FingerCommand.position(theta + math.radians(degrees)), FingerCommand.squeeze())
    for _ in range(200):
        obs = hand.step(command, DT)
        if obs.fault is not None or not obs.moving_left:
            break


# -- the presets and their validation ---------------------------------------------------------


def test_default_and_none_are_what_they_always_were() -> None:
    assert FaultPreset.parse("default").faults() == Faults()
    assert fault_preset("none") == Faults.none()
    default = Faults()
    new = ("grip_std", "grip_lever", "reseat_std_m", "encoder_offset_std_rad", "encoder_drift_std_rad_s",
           "camera_focal_std", "camera_principal_std_px", "camera_height_std_m", "occlusion_rate_hz",
           "occlusion_share")
    assert all(getattr(default, name) == 0.0 for name in new)  # the new faults are off by default
    assert (default.slip_bias, default.slip_std, default.switch_delay_s, default.switch_jitter_s) == (
        0.06, 0.04, 0.0, 0.05)


def test_the_hardware_preset_turns_every_fault_on_within_its_range() -> None:
    hw = Faults.hardware()
    assert fault_preset("hardware") == hw
    assert (hw.slip_bias, hw.slip_std) == (-0.20, 0.20)
    assert hw.switch_range_s(0.5) == pytest.approx((0.3, 0.8))
    assert hw.grip_std > 0 and hw.grip_lever == 1.0 and hw.grip_min == 0.3
    assert hw.reseat_std_m == 0.002 and hw.encoder_offset_std_rad == pytest.approx(math.radians(0.5))
    assert hw.camera_principal_std_px == 5.0 and hw.camera_height_std_m == 0.005
    assert hw.occlusion_rate_hz > 0 and hw.occlusion_share == 0.10
    for f in fields(Faults):
        low, high = RANGES[f.name]
        assert low <= getattr(hw, f.name) <= high, f.name


@pytest.mark.parametrize("name", sorted(RANGES))
def test_a_value_out_of_its_range_is_a_config_error_naming_the_field(name: str) -> None:
    low, high = RANGES[name]
    for bad in (low - 1.0, high + 1.0, math.nan):
        with pytest.raises(ConfigError, match=rf"faults\.{name}: expected"):
            replace(Faults(), **{name: bad})


def test_bad_names_and_values_in_the_api() -> None:
    with pytest.raises(ConfigError, match=r"faults: expected a fault set among default, none, hardware, found 'hw'"):
        fault_preset("hw")
    with pytest.raises(ConfigError, match=r"--fault: expected a fault among .*found 'slip'"):
        fault_preset("hardware", ["slip=0.1"])
    with pytest.raises(ConfigError, match=r"--fault: slip_std: expected a number, found 'lots'"):
        fault_preset("hardware", ["slip_std=lots"])
    with pytest.raises(ConfigError, match=r"--fault: faults.slip_std: expected a number in \[0, 1\], found 2.0"):
        fault_preset("hardware", ["slip_std=2"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        fault_preset("default", ["slip_std"])
    assert fault_preset("hardware", ["slip_bias=0.1"]) == replace(Faults.hardware(), slip_bias=0.1)


def test_the_cli_refuses_bad_fault_input_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    fig5 = str(ROOT / "problems" / "fig5.toml")
    code = main(["run", fig5, "--faults", "hardwre"])
    err = capsys.readouterr().err
    assert code == 2 and "invalid choice: 'hardwre'" in err and err.strip().count("\n") == 0
    for argv, expected in (
        (["--faults", "hardware", "--fault", "grip_min=1.5"], "faults.grip_min: expected a number in [0, 1]"),
        (["--fault", "nope=1"], "--fault: expected a fault among"),
    ):
        code = main(["run", fig5, "--controller", "feedforward", *argv])
        err = capsys.readouterr().err
        assert code == 2 and expected in err and err.strip().count("\n") == 0, err


@needs_cv2
def test_feedforward_runs_end_to_end_under_hardware_faults(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", str(ROOT / "problems" / "fig5.toml"), "--faults", "hardware", "--controller", "feedforward",
                 "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code in (0, 1) and data["schema"] == "vfopt.run/1" and data["controller"] == "feedforward"
    assert data["status"] in ("reached", "not_reached", "limit") and data["metrics"]["time_s"] > 0
    assert len(data["samples"]) > 50
    # The hardware hand is not the gentle default one: the same run there ends elsewhere.
    main(["run", str(ROOT / "problems" / "fig5.toml"), "--controller", "feedforward", "--json"])
    default = json.loads(capsys.readouterr().out)
    assert abs(default["metrics"]["position_error_m"] - data["metrics"]["position_error_m"]) > 1e-4


# -- what each fault does ---------------------------------------------------------------------


def test_a_reseat_lands_off_the_model_by_its_own_seeded_noise() -> None:
    landed = []
    for seed in (0, 1, 2, 0):
        with SimHand(problem(), replace(IDEAL, reseat_std_m=0.002)) as hand:
            hand.reset(seed)
            settle(hand, HH)
            before = hand.true_state().state
            settle(hand, LH)  # the sticking pad changes: the object re-seats flush on the right pad
            after = hand.true_state()
        assert after.seat is Mode.SLIDE_LEFT
        landed.append((after.state.d_left_m - before.d_left_m, after.state.d_right_m - before.d_right_m))
        config = KinematicModel().configuration(after.state, Mode.SLIDE_LEFT)
        assert after.pose.distance_to(config.object) < 1e-9  # on the chain of where it landed
    assert landed[0] == landed[3]  # the same seed, the same landing
    assert len(set(landed[:3])) == 3 and max(abs(d) for pair in landed for d in pair) > 2e-4
    assert all(abs(d) < 0.01 for pair in landed for d in pair)
    with SimHand(problem(), IDEAL) as hand:  # without the fault, exactly where the model says
        hand.reset(0)
        settle(hand, HH)
        settle(hand, LH)
        assert hand.true_state().state == problem().start


def test_friction_switches_take_their_range_and_the_report_comes_at_the_nominal_time() -> None:
    faults = replace(IDEAL, switch_delay_s=-0.2, switch_jitter_s=0.5)
    taken = []
    for seed in range(40):
        with SimHand(problem(), faults) as hand:
            hand.reset(seed)
            obs = hand.step(Command(*HL), DT)
            state = hand.true_state()
            taken.append(state.physical_at_s - (obs.t_s - DT))
            assert state.report_at_s - (obs.t_s - DT) == pytest.approx(0.5)
    assert 0.3 - 1e-9 <= min(taken) < 0.4 and 0.7 < max(taken) <= 0.8 + 1e-9


def test_a_finger_moved_before_a_slow_switch_is_done_moves_under_the_old_friction() -> None:
    faults = replace(IDEAL, switch_delay_s=0.3, switch_jitter_s=0.0)  # 0.8 s, reported at 0.5 s
    with SimHand(problem(), faults) as hand:
        hand.reset(0)
        obs = hand.step(Command(*HL), DT)
        while obs.friction != HL:
            obs = hand.step(Command(*HL), DT)
        assert hand.true_state().friction == HH  # reported, not yet true
        hand.step(Command(*HL), 0.35)
        assert hand.true_state().friction == HL  # and 0.3 s later it is


def test_the_grip_varies_per_move_and_weakens_toward_the_fingertips() -> None:
    base = replace(IDEAL, slip_bias=0.1)
    creeps = []
    for seed in range(5):
        with SimHand(problem(), replace(base, grip_std=0.2)) as hand:
            hand.reset(seed)
            settle(hand, HL)
            slide_left_open(hand, 6)
            s = hand.true_state().state
            creeps.append((s.d_left_m - 0.09) / (s.d_right_m - 0.10))
            assert hand.true_state().left.grip != 1.0
    assert max(creeps) - min(creeps) > 0.02  # one grip per move: the slip ratio differs from move to move
    ratio = {}
    for d_right in (0.075, 0.12):
        with SimHand(problem(FingerState(0.09, d_right, 0)), replace(base, grip_lever=1.0)) as hand:
            hand.reset(0)
            settle(hand, HL)
            slide_left_open(hand, 3)
            s = hand.true_state().state
            ratio[d_right] = (s.d_left_m - 0.09) / (s.d_right_m - d_right)
    # the right finger squeezes: its contact farther out, less normal force, more slip (about d / d_0)
    assert ratio[0.12] / ratio[0.075] == pytest.approx(0.12 / 0.075, rel=0.15)
    assert ratio[0.075] < 0.1 * (0.08 / GRIP_REFERENCE_D_M)


def test_encoder_offsets_drift_and_the_motor_servos_on_its_encoder() -> None:
    faults = replace(IDEAL, encoder_offset_std_rad=math.radians(1.0), encoder_drift_std_rad_s=math.radians(0.01))
    offsets = []
    for seed in (3, 4, 3):
        with SimHand(problem(), faults) as hand:
            obs = hand.reset(seed)
            state = hand.true_state()
            first = obs.theta_left_rad - state.left.theta_rad
            obs = hand.step(Command(), 10.0)
            later = obs.theta_left_rad - hand.true_state().left.theta_rad
            offsets.append((first, later))
            assert first == pytest.approx(state.encoder_offset_rad[0])
            assert later - first == pytest.approx(10.0 * state.encoder_drift_rad_s[0])
    assert offsets[0] == offsets[2] and offsets[0] != offsets[1]
    with SimHand(problem(), faults) as hand:
        hand.reset(3)
        settle(hand, HL)
        target = hand.true_state().left.theta_rad + math.radians(5)
        at_command = hand.true_state().encoder_offset(Finger.LEFT)
        command = Command(*HL, FingerCommand.position(target), FingerCommand.squeeze())
        for _ in range(30):
            obs = hand.step(command, DT)
        true = hand.true_state()
        assert true.left.theta_rad == pytest.approx(target - at_command, abs=1e-9)  # it went to target - offset
        assert obs.theta_left_rad == pytest.approx(true.left.theta_rad + true.encoder_offset(Finger.LEFT), abs=1e-12)
        assert abs(obs.theta_left_rad - target) < abs(at_command)  # the encoder says it (almost) arrived


@needs_cv2
def test_the_camera_renders_with_its_own_seeded_calibration_error() -> None:
    faults = replace(IDEAL, camera_focal_std=0.02, camera_principal_std_px=5.0, camera_height_std_m=0.005)
    cams = []
    for seed in (0, 1, 0):
        with SimHand(FIG5, faults, CameraSettings()) as hand:
            hand.reset(seed)
            cams.append(hand.true_camera())
    believed = Camera()
    assert cams[0] == cams[2] and cams[0] != cams[1]
    for cam in cams:
        assert cam is not None and cam != believed
        assert abs(cam.fx / believed.fx - 1) < 0.1 and cam.fx == cam.fy
        assert 0 < abs(cam.cu - believed.cu) < 25 and 0 < abs(cam.cv - believed.cv) < 25
        assert 0 < abs(cam.distance_m - believed.distance_m) < 0.025
    with SimHand(FIG5, IDEAL, CameraSettings()) as hand:
        hand.reset(0)
        assert hand.true_camera() == believed


@needs_cv2
def test_a_miscalibrated_camera_still_frames_the_reference_marker() -> None:
    """The hardware camera error (2 % focal, 5 px principal point, 5 mm height) moved the reference
    marker, 19 px from the lower edge, out of the frame in 3 of 5 runs: nothing was ever detected."""
    from vfopt.vision.detect import MarkerDetector
    from vfopt.vision.markers import MarkerLayout

    layout = MarkerLayout()
    believed = Camera()
    aim = believed.project(layout.reference_pose.x_m, layout.reference_pose.y_m)
    detector = MarkerDetector(believed, layout)
    for seed in range(8):
        with SimHand(FIG5, replace(Faults.hardware(), occlusion_rate_hz=0.0), CameraSettings(drop_rate=0.0)) as hand:
            hand.reset(seed)
            cam = hand.true_camera()
            assert cam is not None and cam.fx != believed.fx
            u, v = cam.project(layout.reference_pose.x_m, layout.reference_pose.y_m)
            assert abs(float(u) - float(aim[0])) < 1e-6 and abs(float(v) - float(aim[1])) < 1e-6, seed
            obs = hand.step(Command(capture=True), 0.3)
            assert obs.frame is not None
            seen = detector.detect(obs.frame)
            assert seen is not None, seed
            assert seen.pose.distance_to(hand.true_pose()) > 0.0  # the calibration is still off


@needs_cv2
def test_occlusion_events_are_seeded_and_hide_the_marker_for_a_while() -> None:
    faults = replace(IDEAL, occlusion_rate_hz=0.5, occlusion_duration_s=1.0, occlusion_share=0.3)

    def cam(seed: int) -> SimCamera:
        c = SimCamera(FIG5.true_model, CameraSettings(drop_rate=0.0, noise_std=0.0), faults=faults)
        c.reset(seed)
        config = FIG5.true_model.configuration(FIG5.start, Mode.SLIDE_RIGHT)
        for i in range(1201):
            c.record(Snapshot(i / 30.0, config.theta_left_rad, config.theta_right_rad, config.object))
        return c

    times = np.arange(0.0, 40.0, 1 / 30)
    a = cam(5)
    pattern = [a.occlusion(t) for t in times]
    b = cam(5)
    assert [b.occlusion(t) for t in times[::-1]][::-1] == pattern  # any order of asking, the same events
    other = cam(6)
    assert [other.occlusion(t) for t in times] != pattern
    covered = np.mean([e is not None for e in pattern])
    assert 0.1 < covered < 0.6  # rate 0.5 Hz, 1 s each: about a third of the time
    kinds = {e.occluder.kind for e in pattern if e is not None}
    assert len(kinds) >= 2 and all(0 <= e.occluder.share <= 0.3 for e in pattern if e is not None)
    hidden = next(i for i, e in enumerate(pattern) if e is not None and e.occluder.share > 0.05)
    clear = next(i for i, e in enumerate(pattern) if e is None)
    a.settings = CameraSettings(drop_rate=0.0, noise_std=0.0, latency_s=0.0)
    plain = SimCamera(FIG5.true_model, a.settings)
    plain.reset(5)
    for s in a._history:
        plain.record(s)
    assert not np.array_equal(a.frame(times[hidden])[0], plain.frame(times[hidden])[0])  # the occluder is drawn
    assert np.array_equal(a.frame(times[clear])[0], plain.frame(times[clear])[0])
