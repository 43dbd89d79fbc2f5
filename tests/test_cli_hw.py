"""``vfopt hw`` and ``vfopt run --backend emulated|hardware`` end to end, on the emulated rig."""

from __future__ import annotations

import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vfopt.cli import main
from vfopt.hardware import available as hardware_available
from vfopt.vision import available as vision_available

ROOT = Path(__file__).resolve().parents[1]
FIG5 = str(ROOT / "problems" / "fig5.toml")
CONFIG = ROOT / "hardware" / "vf_hand.toml"

pytestmark = pytest.mark.skipif(hardware_available() is not None, reason=str(hardware_available()))


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_hw_scan_finds_the_emulated_motors(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "hw", "scan", "--emulated", "--baud", "57600,1000000", "--ids", "1-30")
    assert code == 0, err
    assert "ID  20  XM430-W350 (model 1020)  firmware 48  at 1000000 baud  (the left motor" in out
    assert "ID  21  XM430-W350" in out and out.rstrip().endswith("found 2 motors")


def test_hw_check_passes_on_the_emulated_hand(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "hw", "check", "--emulated")
    assert code == 0, out + err
    assert "FAIL" not in out
    for words in ("operating mode 5", "bus watchdog 100 ms", "friction {low, high}: acknowledged",
                  "Hand conformance"):
        assert words in out
    assert out.rstrip().endswith("checks passed")


def test_hw_calibrate_finds_the_rigs_drift_and_writes_only_the_calibration(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from vfopt.commands.hw import EMULATED_DRIFT_TICKS
    from vfopt.hardware.config import load_hand_config

    path = tmp_path / "vf_hand.toml"
    shutil.copy(CONFIG, path)
    before = path.read_text()
    monkeypatch.setattr("sys.stdin", io.StringIO("\n\n\n\n\n\n"))
    code, out, err = run(capsys, "hw", "calibrate", "--emulated", "--hardware", str(path))
    assert code == 0, err
    assert out.count("press Enter") == 6 and f"wrote the [calibration] tables of {path}" in out
    old, new = load_hand_config(CONFIG).calibration, load_hand_config(path).calibration
    for finger in ("left", "right"):
        a, b = getattr(old, finger), getattr(new, finger)
        assert b.offset_ticks == pytest.approx(a.offset_ticks + EMULATED_DRIFT_TICKS, abs=1.0)
        assert b.ticks_per_deg == pytest.approx(a.ticks_per_deg, rel=0.01)
    kept = [line for line in before.splitlines() if "offset_ticks" not in line and "ticks_per_deg =" not in line]
    after = path.read_text().splitlines()
    assert all(line in after for line in kept)  # every other line as it was


def test_hw_calibrate_stops_in_one_line_when_stdin_ends(capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))
    code, _, err = run(capsys, "hw", "calibrate", "--emulated")
    assert code == 2 and err.count("\n") == 1 and "stdin closed" in err


def test_hw_jog_moves_one_finger_a_little(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "hw", "jog", "--emulated", "--finger", "right", "--deg", "2")
    assert code == 0, err
    moved = float(out.split("moved ")[1].split(" deg")[0])
    assert 1.0 < moved < 2.5
    code, _, err = run(capsys, "hw", "jog", "--emulated", "--finger", "left", "--deg", "30")
    assert code == 2 and "--deg: expected a number >= -10 deg and <= 10 deg, found '30'" in err and err.count("\n") == 1


@pytest.mark.skipif(vision_available() is not None, reason=str(vision_available()))
def test_fig5_hybrid_on_the_emulated_hand_reaches_the_goal_as_on_the_simulator(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "run", FIG5, "--controller", "hybrid", "--backend", "emulated", "--json")
    assert code == 0, err
    emulated = json.loads(out)
    code, out, err = run(capsys, "run", FIG5, "--controller", "hybrid", "--backend", "sim", "--json")
    assert code == 0, err
    sim = json.loads(out)
    assert emulated["status"] == sim["status"] == "reached" and emulated["backend"] == "emulated"
    a, b = emulated["samples"][-1]["object_true"], sim["samples"][-1]["object_true"]
    assert math.hypot(a["x_m"] - b["x_m"], a["y_m"] - b["y_m"]) < 0.001
    counters = emulated["stats"]["counters"]
    assert counters["bus_packets_sent"] > emulated["stats"]["steps"] * 2  # a read and a write per period
    assert counters["friction_packets_sent"] >= emulated["stats"]["steps"]
    assert {"bus_retries", "bus_timeouts", "friction_retries"} <= set(counters)
    assert "counters" not in sim["stats"] and "fault" not in sim  # the simulator's JSON is as it was


def test_run_on_the_hardware_backend_without_a_hand_fails_in_one_line_naming_the_port(tmp_path: Path) -> None:
    path = tmp_path / "vf_hand.toml"
    path.write_text(CONFIG.read_text().replace('"/dev/vf-hand-motors"', '"/dev/vf-nothing-here"'))
    done = subprocess.run([sys.executable, "-m", "vfopt", "run", FIG5, "--backend", "hardware", "--hardware",
                           str(path)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1, done.stderr  # one line: no traceback, no log lines
    assert "/dev/vf-nothing-here" in done.stderr and "cannot open the port" in done.stderr


def test_backend_options_are_checked(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "run", FIG5, "--camera", "cam.toml")
    assert code == 2 and "for --backend hardware" in err
    code, _, err = run(capsys, "run", FIG5, "--hardware", str(CONFIG))
    assert code == 2 and "--hardware is for --backend emulated or hardware" in err
