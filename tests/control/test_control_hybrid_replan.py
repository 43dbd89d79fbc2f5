"""Hybrid plans again from the measured state where following its plan stalls (vfopt/control/hybrid.py)."""

from __future__ import annotations

import pytest
from task3_pairs import later_pair

import vfopt
from vfopt.control.hybrid import Hybrid, HybridParams
from vfopt.errors import ConfigError
from vfopt.execution import RunStatus, run
from vfopt.run_serialize import run_to_json
from vfopt.sim import CameraSettings, SimHand
from vfopt.sim.faults import fault_preset


def test_a_hybrid_run_that_stalls_plans_again_from_where_the_object_is_and_reaches() -> None:
    """Set H's task 3 pair 1 (drawn at the end of session 6: --pair-seed 44563; run seed 36749) under
    hardware faults: the offline plan, made on the 2.0 cm cube, leads the 2.5 cm one to a stall 2.1 cm
    from the goal. Without replans hybrid ends there; with them it plans from
    the measured state on the size it has taken, and reaches. Closed-loop runs change with every change
    to the servo: if the first half stops stalling, find another stalling run (hybrid's stalled runs of
    ``experiments/table2.py --controllers hybrid``'s sets, run as here with ``stuck_replans=0``) rather than
    loosen the test. (Pair 3, seed 36751, served until the last approach learnt the slide's creep, in
    session 8: without replans it then reached too.)"""
    problem = later_pair("H", 1)
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    results = {}
    for replans in (0, 3):
        hand = SimHand(problem, fault_preset("hardware"), CameraSettings())
        controller = Hybrid.from_plan(plan, problem, hybrid=HybridParams(stuck_replans=replans))
        results[replans] = run(controller, hand, problem, seed=36749)
    assert results[0].status is RunStatus.STALLED, results[0].message
    assert results[3].status is RunStatus.REACHED, results[3].message
    events = [e for s in run_to_json(results[3], problem.name)["samples"] for e in s.get("events", [])]
    assert 1 <= len(events) <= 3
    assert all(e["kind"] == "replan" and e["reason"] == "stuck" and e["planning_time_s"] > 0 for e in events)
    assert events[0]["adopted"] and events[0]["object_width_m"] == pytest.approx(0.025, abs=0.0015)
    # up to the first replan, the two runs are the same run
    first = next(i for i, s in enumerate(results[3].samples) if s.note is not None and s.note.events)
    assert first > 0 and results[0].samples[:first] == results[3].samples[:first]


def test_a_stall_decided_with_the_marker_hidden_plans_again_too() -> None:
    """Set F's task 3 pair 28 (drawn in session 6: --pair-seed 99848; run seed 36867) under hardware faults
    with the marker hidden 1 s at 1 Hz, 10 % of it: hybrid stalls on a pose predicted from the encoders,
    where a replan only from seen poses would leave the run to end. Replan plans from a prediction on a
    stall; so does hybrid. (Seeded runs change with the servo and the plant: set L's pairs 1 and 2
    served before session 8's last approach and its creep fix; find another such run with the
    occlusion variant rather than loosen the test.)"""
    from dataclasses import replace

    problem = later_pair("F", 28)
    plan = vfopt.plan(problem, epsilon=2.0, beta=0.1)
    faults = replace(fault_preset("hardware"), occlusion_rate_hz=1.0, occlusion_duration_s=1.0, occlusion_share=0.10)
    result = run(Hybrid.from_plan(plan, problem), SimHand(problem, faults, CameraSettings()), problem, seed=36867)
    assert result.status is RunStatus.REACHED, result.message
    predicted = [s for s in result.samples if s.note is not None and s.note.events and s.note.object_predicted]
    assert predicted, "no replan was made on a predicted pose: the case tests nothing"


def test_hybrid_refuses_a_negative_replan_count() -> None:
    with pytest.raises(ConfigError, match="stuck_replans"):
        HybridParams(stuck_replans=-1)


def test_hybrid_and_replan_states_report_their_servos_iteration() -> None:
    """As IBVS's state does: what a loop or a benchmark that counts decisions reads (benchmarks/vision.py
    read 0 from hybrid's state, so its runs' decision steps went uncounted)."""
    from vfopt.control.hybrid import HybridState
    from vfopt.control.replan import Planned, ReplanState
    from vfopt.control.servo_state import Phase, ServoState
    from vfopt.model import Mode
    from vfopt.model.state import Friction

    servo = ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), Mode.SLIDE_RIGHT, 0.0, iteration=7)
    assert HybridState(servo).iteration == 7
    assert ReplanState(servo, Planned((), 0.025)).iteration == 7
