"""Every fault injected in the emulated devices ends the run as documented: status, safe state, samples.

fig5 with the hybrid controller on the emulated hand; each fault starts 1 s into the run
(RigFaults.from_s) so the hand opens cleanly. Short reply timeouts (42 ms for a motor, 100 ms for
the friction servos) keep the retries quick.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable

import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("serial")
pytest.importorskip("cv2")

from vfopt.backends import Fault, Finger
from vfopt.control import ControllerKind, make_controller
from vfopt.control.hybrid import HYBRID_SERVO
from vfopt.execution import RunResult, RunStatus, run
from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.emulator.pty import LinkFaults
from vfopt.hardware.emulator.rig import EmulatedHand, RigFaults, make_emulated_hand
from vfopt.hardware.hand import Interrupted
from vfopt.model.state import Friction
from vfopt.planning.base import Budget
from vfopt.planning.registry import REGISTRY
from vfopt.problem import load_problem
from vfopt.sim import CameraSettings, Faults

FIG5 = load_problem("problems/fig5.toml")
PLAN = REGISTRY.create("wastar-smooth").solve(FIG5, Budget(time_s=30.0))
HOLD_UNITS = dxl.current_units(0.32)
HIGH_HIGH = (Friction.HIGH, Friction.HIGH)
START_S = 1.0


def emulated(rig_faults: RigFaults, camera: CameraSettings | None = None, *, latency_ms: float = 20.0,
             friction_timeout_s: float = 0.1) -> EmulatedHand:
    return make_emulated_hand(FIG5, Faults(), camera or CameraSettings(), rig_faults=rig_faults, seed=2,
                              latency_ms=latency_ms, friction_timeout_s=friction_timeout_s)


def run_hybrid(hand: EmulatedHand) -> RunResult:
    controller = make_controller(ControllerKind.HYBRID, FIG5, plan=PLAN, ibvs=HYBRID_SERVO)
    return run(controller, hand, FIG5, seed=2)


def holding(hand: EmulatedHand, finger: Finger) -> bool:
    motor = hand.rig.motors[finger]
    return (motor.torque and motor.get(dxl.GOAL_CURRENT) == HOLD_UNITS
            and abs(motor.get(dxl.GOAL_POSITION) - motor.get(dxl.PRESENT_POSITION)) <= 3)


def stopped_by_watchdog(hand: EmulatedHand, finger: Finger) -> bool:
    motor = hand.rig.motors[finger]
    return motor.watchdog_tripped and motor.get(dxl.GOAL_POSITION) == motor.get(dxl.PRESENT_POSITION)


def assert_ended(result: RunResult, fault: Fault, *words: str) -> None:
    assert result.status is RunStatus.FAULT
    assert result.fault is fault
    assert result.message.startswith(f"{fault.value}: ")
    for word in words:
        assert word in result.message, result.message
    times = [s.t_s for s in result.samples]
    assert times == sorted(times) and len(times) == len(set(times))
    assert times[-1] > START_S  # every sample up to the fault, and the safe steps after it, are kept
    assert len(times) >= START_S * 30


MOTORS_ON_A_PTY = "left motor (ID 20) and right motor (ID 21) on /dev/pts/"

CASES: dict[str, tuple[RigFaults, CameraSettings | None, Fault, tuple[str, ...], Callable[[EmulatedHand], bool]]] = {
    "dropped replies": (
        RigFaults(motor_link=LinkFaults(drop_rate=1.0), from_s=START_S), None, Fault.COMMUNICATION,
        (MOTORS_ON_A_PTY, "no status packet arrived", "(4 tries)"),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
    "corrupted replies": (
        RigFaults(motor_link=LinkFaults(corrupt_rate=1.0), from_s=START_S), None, Fault.COMMUNICATION,
        (MOTORS_ON_A_PTY, "status packet was corrupt", "(4 tries)"),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
    "late replies": (
        RigFaults(motor_link=LinkFaults(late_rate=1.0, late_s=0.25), from_s=START_S), None, Fault.COMMUNICATION,
        (MOTORS_ON_A_PTY, "no status packet arrived"),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
    "overload": (
        RigFaults(overload=(Finger.RIGHT, START_S)), None, Fault.OVERLOAD,
        ("right motor (ID 21) on /dev/pts/", "overload (a persistent load above the maximum output)",
         "its torque is off"),
        lambda h: holding(h, Finger.LEFT) and not h.rig.motors[Finger.RIGHT].torque),
    "motor port vanishes": (
        RigFaults(motor_link=LinkFaults(vanish_after=120)), None, Fault.COMMUNICATION,
        (MOTORS_ON_A_PTY, "the port failed"),
        lambda h: stopped_by_watchdog(h, Finger.LEFT) and stopped_by_watchdog(h, Finger.RIGHT)),
    "friction servos never acknowledge": (
        RigFaults(friction_never_acks=True, from_s=START_S), None, Fault.COMMUNICATION,
        ("friction servos on /dev/pts/", "no acknowledgement", "after 4 attempts"),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
    "friction port vanishes": (
        RigFaults(friction_link=LinkFaults(vanish_after=40)), None, Fault.COMMUNICATION,
        ("friction servos on /dev/pts/",),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
    "dropped camera frames": (
        RigFaults(), CameraSettings(drop_rate=0.5, drop_burst=40), Fault.COMMUNICATION,
        ("camera 0: no new frame for",),
        lambda h: holding(h, Finger.LEFT) and holding(h, Finger.RIGHT)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_an_injected_fault_ends_the_run_with_its_status_the_hand_safe_and_the_samples_saved(name: str) -> None:
    rig_faults, camera, fault, words, safe = CASES[name]
    hand = emulated(rig_faults, camera)
    result = run_hybrid(hand)
    assert_ended(result, fault, *words)
    assert safe(hand), {f: (m.torque, m.get(dxl.GOAL_CURRENT), m.get(dxl.BUS_WATCHDOG))
                        for f, m in hand.rig.motors.items()}
    assert hand.rig.servos.commanded == HIGH_HIGH  # by the host, or by the firmware's own watchdog
    assert not hand.rig.motor_server.counters.vanished or "vanishes" in name


def test_occasional_dropped_and_corrupted_replies_are_retried_and_counted() -> None:
    # Longer reply timeouts than the other tests': here only the injected faults may fail a try. With
    # 42 ms, a loaded machine (the full suite beside other work, load 10 on 2 cores) once kept the
    # emulator's thread from answering four tries in a row.
    hand = emulated(RigFaults(motor_link=LinkFaults(drop_rate=0.03, corrupt_rate=0.03),
                              friction_link=LinkFaults(drop_rate=0.03)), latency_ms=80.0, friction_timeout_s=0.3)
    result = run_hybrid(hand)
    counters = result.stats.counters
    assert result.status is RunStatus.REACHED, result.message
    assert counters["bus_retries"] > 0 and counters["bus_timeouts"] > 0 and counters["bus_corrupt"] > 0
    assert counters["friction_retries"] > 0
    assert counters["bus_packets_received"] < counters["bus_packets_sent"]


def test_sigint_mid_run_leaves_the_emulated_motors_holding_and_both_surfaces_high() -> None:
    hand = emulated(RigFaults())
    advance = hand.rig.advance
    sent = []

    def advance_then_interrupt(seconds: float) -> None:
        advance(seconds)
        if hand.rig.now_s >= 2.0 and not sent:
            sent.append(hand.rig.now_s)
            os.kill(os.getpid(), signal.SIGINT)  # delivered to this (the main) thread at once

    hand.rig.advance = advance_then_interrupt  # type: ignore[method-assign]
    previous = signal.getsignal(signal.SIGINT)
    with pytest.raises(Interrupted, match="SIGINT"):
        run_hybrid(hand)
    assert sent
    assert signal.getsignal(signal.SIGINT) is previous  # the hand's handler is gone with the hand
    assert holding(hand, Finger.LEFT) and holding(hand, Finger.RIGHT)  # the safe command was the last
    assert hand.rig.servos.commanded == HIGH_HIGH


def test_sigterm_while_open_is_an_interruption_and_the_hand_is_left_safe() -> None:
    hand = make_emulated_hand(FIG5, Faults(), seed=2, latency_ms=20.0)
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted, match="SIGTERM") as caught, hand:
        hand.reset(0)
        os.kill(os.getpid(), signal.SIGTERM)
        hand.rig.clock.sleep(1.0)  # not reached: the handler raises first
    assert caught.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is previous
    assert holding(hand, Finger.LEFT) and holding(hand, Finger.RIGHT)
    assert hand.rig.servos.commanded == HIGH_HIGH
