"""The run loop (vfopt/execution.py): endings, the safe state, samples, metrics and the run JSON."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent / "control"))
from standin_perception import no_render, truth

from vfopt.backends import SAFE, Command, Drive, FingerCommand
from vfopt.control.base import ControlOutput, Feedback
from vfopt.control.ibvs import Ibvs
from vfopt.errors import VfoptError
from vfopt.execution import (
    RunOptions,
    RunSample,
    RunStatus,
    SwitchCounter,
    count_switches,
    goal_pose,
    measure,
    run,
)
from vfopt.model import ObjectPose
from vfopt.model.state import Friction
from vfopt.problem import load_problem
from vfopt.run_serialize import RUN_SCHEMA, run_to_json
from vfopt.sim import CameraSettings, Faults, SimHand

FIG5 = load_problem("problems/fig5.toml")
HL = (Friction.HIGH, Friction.LOW)


@dataclass(frozen=True)
class Scripted:
    """A controller that sends one command for ever (or raises after some steps)."""

    command: Command
    name: str = "scripted"
    raise_after: int | None = None

    def start(self, feedback: Feedback) -> int:
        return 0

    def step(self, state: int, feedback: Feedback) -> ControlOutput[int]:
        if self.raise_after is not None and state >= self.raise_after:
            raise VfoptError("the controller gave up with an error")
        return ControlOutput(self.command, state + 1)


def open_left_beyond_its_limit() -> Command:
    return Command(*HL, FingerCommand.position(FIG5.true_model.hand.left_range.max_rad + 0.2), FingerCommand.squeeze())


class Recording(SimHand):
    """A simulated hand that remembers every command it was sent."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.commands: list[Command] = []

    def step(self, command: Command, duration_s: float):
        self.commands.append(command)
        return super().step(command, duration_s)


def assert_left_safe(hand: Recording) -> None:
    last = hand.commands[-1]
    assert last.friction == (Friction.HIGH, Friction.HIGH)
    assert last.left.drive is Drive.HOLD and last.right.drive is Drive.HOLD


def test_a_finger_at_its_joint_limit_ends_the_run_as_limit_and_leaves_the_hand_safe() -> None:
    hand = Recording(FIG5, Faults.none())
    result = run(Scripted(open_left_beyond_its_limit()), hand, FIG5)
    assert result.status in (RunStatus.LIMIT,)
    assert "limit" in result.message
    assert_left_safe(hand)
    assert result.samples[-1].friction_left is Friction.HIGH and result.samples[-1].friction_right is Friction.HIGH
    assert len(result.samples) > 30  # every sample so far is kept


def test_an_error_inside_the_loop_ends_the_run_as_fault_with_its_samples() -> None:
    hand = Recording(FIG5, Faults.none())
    result = run(Scripted(Command(*HL), raise_after=20), hand, FIG5)
    assert result.status is RunStatus.FAULT and "gave up with an error" in result.message
    assert len(result.samples) >= 21
    assert_left_safe(hand)


def test_a_refused_command_is_a_fault_not_a_crash() -> None:
    hand = Recording(FIG5, Faults.none())
    result = run(Scripted(Command(Friction.LOW, Friction.LOW)), hand, FIG5)
    assert result.status is RunStatus.FAULT and "{low, low}" in result.message
    assert_left_safe(hand)


def test_the_run_time_cap_ends_an_endless_controller() -> None:
    result = run(Scripted(SAFE), SimHand(FIG5, Faults.none()), FIG5, options=RunOptions(max_time_s=2.0))
    assert result.status is RunStatus.NOT_REACHED and "time cap of 2 s" in result.message
    assert result.metrics.time_s == pytest.approx(2.0, abs=0.05)


def test_switches_count_changes_between_motions_not_passes_through_high_high() -> None:
    def sample(friction: tuple[Friction, Friction], moving: bool) -> RunSample:
        return RunSample(0.0, friction[0], friction[1], 0.0, 0.0, moving, None, None)

    hh, lh = (Friction.HIGH, Friction.HIGH), (Friction.LOW, Friction.HIGH)
    seq = [sample(hh, False), sample(HL, True), sample(hh, False), sample(lh, True), sample(hh, True),
           sample(hh, False), sample(HL, False)]
    assert count_switches(tuple(seq)) == 3  # {H,L} -> {L,H} -> roll {H,H} -> re-seat {H,L}


def switches_by_runs(samples: list[tuple[tuple[Friction, Friction], bool]]) -> int:
    """The rule written out over whole runs: drop {high, high} runs without motion, count changes."""
    runs: list[list[object]] = []
    for config, moving in samples:
        if not runs or runs[-1][0] != config:
            runs.append([config, False])
        runs[-1][1] = runs[-1][1] or moving
    kept = [c for c, moved in runs if moved or c != (Friction.HIGH, Friction.HIGH)]
    return sum(1 for a, b in zip(kept, kept[1:]) if a != b)


CONFIGS = st.sampled_from([(Friction.HIGH, Friction.HIGH), (Friction.HIGH, Friction.LOW),
                           (Friction.LOW, Friction.HIGH)])


@given(st.lists(st.tuples(CONFIGS, st.booleans()), max_size=40))
def test_the_running_switch_count_agrees_with_the_rule_after_every_sample(
    samples: list[tuple[tuple[Friction, Friction], bool]],
) -> None:
    counter = SwitchCounter()
    for i, (config, moving) in enumerate(samples):
        counter.add(config, moving)
        assert counter.switches == switches_by_runs(samples[: i + 1])
    as_samples = tuple(RunSample(0.0, c[0], c[1], 0.0, 0.0, m, None, None) for c, m in samples)
    assert count_switches(as_samples) == switches_by_runs(samples)


def test_metrics_use_the_true_pose_when_known() -> None:
    goal = ObjectPose(0.0, 0.1, 0.0)
    samples = (RunSample(0.0, *HL, 0.0, 0.0, True, ObjectPose(0.0, 0.0, 0.0), None),
               RunSample(1.0, *HL, 0.0, 0.0, True, ObjectPose(0.0, 0.03, 0.0), ObjectPose(0.0, 0.09, 0.0)),
               RunSample(2.0, *HL, 0.0, 0.0, False, ObjectPose(0.0, 0.04, math.radians(5)), None))
    m = measure(samples, goal, 2.0)
    assert m.position_error_m == pytest.approx(0.06) and m.path_length_m == pytest.approx(0.04)
    assert m.orientation_error_deg == pytest.approx(5.0) and m.time_s == 2.0 and m.switches == 0


def test_an_ibvs_run_records_samples_and_writes_the_run_json(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    hand = SimHand(FIG5, Faults(), CameraSettings())
    result = run(Ibvs.for_problem(FIG5), hand, FIG5, seed=2, perceive=truth(hand))
    assert result.success and result.goal == goal_pose(FIG5)
    data = json.loads(json.dumps(run_to_json(result, FIG5.name, {"plan": None}), allow_nan=False))
    assert data["schema"] == RUN_SCHEMA and data["status"] == "reached" and data["seed"] == 2
    assert set(data["metrics"]) == {"position_error_m", "orientation_error_deg", "time_s", "path_length_m", "switches"}
    assert data["metrics"]["position_error_m"] <= 0.001
    first = data["samples"][0]
    assert set(first) >= {"t_s", "friction", "theta_left_rad", "theta_right_rad", "object_true", "object_measured"}
    assert first["friction"] == {"left": "high", "right": "high"}
    assert sum(1 for s in data["samples"] if s["object_measured"] is not None) > 5
    times = [s["t_s"] for s in data["samples"]]
    assert times == sorted(times)


@dataclass(frozen=True)
class Noting:
    """A controller that notes an event and a predicted pose on every third step, and times out at 2 s."""

    name: str = "noting"

    def start(self, feedback: Feedback) -> int:
        return 0

    def step(self, state: int, feedback: Feedback) -> ControlOutput[int]:
        from vfopt.control.base import ControlEvent, EventKind, StepNote, Verdict

        verdict = Verdict.NOT_REACHED if feedback.t_s >= 2.0 else Verdict.CONTINUE
        note = None
        if state % 3 == 0:
            event = ControlEvent(EventKind.REPLAN, "segment: exact", (("planning_time_s", 0.002), ("status", "exact")))
            note = StepNote((event,), ObjectPose(0.01, 0.1, 0.0), 0.025, 0.0003)
        return ControlOutput(Command(capture=True), state + 1, verdict, "done" if verdict.final else "", note)


def test_a_controllers_notes_land_on_the_sample_of_their_step_and_in_the_json(monkeypatch: pytest.MonkeyPatch) -> None:
    no_render(monkeypatch)
    hand = SimHand(FIG5, Faults(), CameraSettings())
    result = run(Noting(), hand, FIG5, perceive=truth(hand))
    noted = [s for s in result.samples if s.note is not None]
    assert len(noted) == math.ceil(result.stats.steps / 3)
    assert result.stats.decision_p95_s > 0.0
    data = json.loads(json.dumps(run_to_json(result, FIG5.name)))
    events = [e for s in data["samples"] for e in s.get("events", [])]
    assert len(events) == len(noted) and events[0] == {"kind": "replan", "message": "segment: exact",
                                                      "planning_time_s": 0.002, "status": "exact"}
    assert sum(1 for s in data["samples"] if s["object_predicted"] is not None) == len(noted)
    assert data["estimate"] == {"object_width_m": 0.025, "object_width_std_m": 0.0003}
    assert data["stats"]["decision_p95_s"] == result.stats.decision_p95_s
