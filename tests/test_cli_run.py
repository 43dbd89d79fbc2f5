"""``vfopt run`` end to end on the simulator, with the rendered camera and ArUco detection."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vfopt.cli import main
from vfopt.control.registry import CONTROLLERS
from vfopt.vision import available

ROOT = Path(__file__).resolve().parents[1]
FIG5 = str(ROOT / "problems" / "fig5.toml")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.skipif(available() is not None, reason=str(available()))
def test_fig5_hybrid_on_the_simulator_reaches_the_goal_within_a_millimetre(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "run", FIG5, "--controller", "hybrid", "--backend", "sim", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["schema"] == "vfopt.run/1" and data["status"] == "reached"
    assert data["controller"] == "hybrid" and data["backend"] == "sim" and data["seed"] == 0
    metrics = data["metrics"]
    assert metrics["position_error_m"] <= 0.001
    assert metrics["time_s"] > 0 and metrics["path_length_m"] > 0.1 and metrics["switches"] >= 2
    assert data["plan"]["status"] == "exact"
    assert data["servo"] == {"roll_at": "first-fit", "step_rule": "decompose", "servo": "full"}
    samples = data["samples"]
    assert len(samples) > 100
    assert all(s["object_true"] is not None for s in samples)
    assert sum(1 for s in samples if s["object_measured"] is not None) > 10  # ArUco detections


@pytest.mark.skipif(available() is not None, reason=str(available()))
def test_ibvs_summary_plot_and_video(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plot, video = tmp_path / "fig5.png", tmp_path / "fig5.gif"
    code, out, err = run(capsys, "run", FIG5, "--controller", "ibvs", "--seed", "1", "--plot", str(plot),
                         "--video", str(video))
    assert code == 0, err
    for word in ("reached", "accuracy", "time taken", "path length", "switches"):
        assert word in out
    assert plot.stat().st_size > 10_000 and video.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    from PIL import Image, ImageSequence

    taken = float(out.split("time taken")[1].split()[0])
    with Image.open(video) as gif:
        assert gif.size == (640, 480)  # the camera's resolution
        frames = list(ImageSequence.Iterator(gif))
        shown_s = sum(frame.info["duration"] for frame in frames) / 1000
        colours = {colour for frame in frames for _, colour in frame.convert("RGB").getcolors(1 << 16)}
    assert abs(shown_s - taken) <= 0.6, (shown_s, taken)  # real time: the frames 0.2 s apart, each shown 0.2 s
    assert {(230, 40, 40), (40, 110, 240), (40, 200, 60), (255, 255, 0)} <= colours  # goal, reference, object, time


def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "run", FIG5, "--video", "out.mp4")
    assert code == 2 and err.strip().count("\n") == 0 and "expected a file name ending in .gif" in err
    code, _, err = run(capsys, "run", FIG5, "--controller", "hybird")
    assert code == 2 and err == ("vfopt: error: --controller: unknown controller 'hybird'; did you mean 'hybrid'? "
                                 f"(known: {', '.join(CONTROLLERS.names())})\n")
    code, _, err = run(capsys, "run", FIG5, "--backend", "simm")
    assert code == 2 and "--backend: unknown backend 'simm'; did you mean 'sim'?" in err
    code, _, err = run(capsys, "run", FIG5, "--backend-option", "port")
    assert code == 2 and "--backend-option: expected KEY=VALUE, found 'port'" in err
    code, _, err = run(capsys, "run", FIG5, "--backend", "hardware", "--backend-option", "camra=c.toml")
    assert code == 2 and ("--backend-option: backend 'hardware' has no option 'camra'; did you mean 'camera'? "
                          "(its options: hardware, camera)") in err
    code, _, err = run(capsys, "run", str(ROOT / "problems" / "table2_task1.toml"))
    assert code == 2 and "--case" in err


@pytest.mark.skipif(available() is not None, reason=str(available()))
def test_hybrid_rolls_from_a_measured_state_just_beyond_finger_travel(capsys: pytest.CaptureFixture[str]) -> None:
    # Table II task 3, pair 4: the plan rolls at d_R = 13.0 cm and the measured state reads
    # 13.04 cm; the roll used to be planned from the raw estimate and end the run as a fault.
    task3 = str(ROOT / "problems" / "table2_task3.toml")
    code, out, err = run(capsys, "run", task3, "--case", "4", "--controller", "hybrid", "--seed", "0", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "reached"
    assert data["metrics"]["position_error_m"] <= 0.001


def test_roll_at_choices_are_the_servos() -> None:
    from vfopt.commands.run import ROLL_RULES
    from vfopt.control.ibvs import ROLL_RULES as SERVO_RULES

    assert ROLL_RULES == SERVO_RULES


@pytest.mark.skipif(available() is not None, reason=str(available()))
def test_roll_at_first_fit_takes_a_shorter_path_than_the_papers_extreme_rule(
        capsys: pytest.CaptureFixture[str]) -> None:
    task3 = str(ROOT / "problems" / "table2_task3.toml")
    paths = {}
    for rule in ("extreme", "first-fit"):
        code, out, err = run(capsys, "run", task3, "--case", "4", "--controller", "ibvs", "--roll-at", rule,
                             "--seed", "104", "--json")
        assert code == 0, err
        data = json.loads(out)
        assert data["status"] == "reached" and data["servo"]["roll_at"] == rule
        paths[rule] = data["metrics"]["path_length_m"]
    assert paths["first-fit"] < paths["extreme"]
