"""HardwareHand over the emulated rig: set-up at open, the command -> register mapping, timing, safety."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("serial")

from vfopt.backends import SAFE, Command, Fault, Finger, FingerCommand, HandStateError
from vfopt.errors import ConfigError
from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.config import HandConfig, MotorConfig
from vfopt.hardware.emulator.pty import LinkFaults
from vfopt.hardware.emulator.rig import EmulatedHand, RigFaults, make_emulated_hand
from vfopt.hardware.hand import SQUEEZE_MARGIN_RAD
from vfopt.hardware.protocol2 import Instruction, Packet, PacketReader
from vfopt.model.state import Friction
from vfopt.problem import load_problem
from vfopt.sim import Faults

FIG5 = load_problem("problems/fig5.toml")
STEP = 1.0 / 30.0
HOLD_UNITS = dxl.current_units(0.32)


class Tap:
    """Records every instruction packet the host sends to the emulated motors."""

    def __init__(self, device: object) -> None:
        self.device = device
        self.reader = PacketReader()
        self.packets: list[Packet] = []

    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        self.packets += self.reader.feed(data)
        return self.device.feed(data, baud)  # type: ignore[attr-defined,no-any-return]


@pytest.fixture
def hand() -> Iterator[EmulatedHand]:
    hand = make_emulated_hand(FIG5, Faults.none(), seed=3, latency_ms=20.0, friction_timeout_s=0.1)
    tap = Tap(hand.rig.bus)
    hand.rig.motor_server.device = tap
    hand.tap = tap  # type: ignore[attr-defined]
    with hand:
        yield hand


def test_open_sets_up_both_motors_once(hand: EmulatedHand) -> None:
    cfg = hand.config
    for finger in Finger:
        motor = hand.rig.motors[finger]
        assert motor.get(dxl.OPERATING_MODE) == dxl.OperatingMode.CURRENT_BASED_POSITION
        assert motor.get(dxl.CURRENT_LIMIT) == dxl.current_units(cfg.current_limit_a)
        assert motor.torque
        assert motor.get(dxl.BUS_WATCHDOG) == cfg.watchdog_ms // 20
        assert motor.memory[168:216] == dxl.indirect_table()
        assert abs(motor.get(dxl.GOAL_POSITION) - motor.get(dxl.PRESENT_POSITION)) <= 2  # holding where it was
        assert motor.get(dxl.GOAL_CURRENT) == HOLD_UNITS
    tap: Tap = hand.tap  # type: ignore[attr-defined]
    opened = len(tap.packets)
    hand.reset(0)
    for _ in range(20):
        hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(1.6), FingerCommand.squeeze()), STEP)
    hand.step(SAFE, STEP)
    after = tap.packets[opened:]
    eeprom_writes = [p for p in after if p.instruction == Instruction.WRITE and (p.params[0] | p.params[1] << 8) < 64]
    assert eeprom_writes == []
    kinds = {Instruction(p.instruction).name for p in after}
    assert kinds == {"FAST_SYNC_READ", "SYNC_WRITE"}  # one read and one write per period, nothing else


def test_each_drive_maps_onto_goal_position_current_and_profile_velocity(hand: EmulatedHand) -> None:
    cfg = hand.config
    obs = hand.reset(0)
    left, right = hand.rig.motors[Finger.LEFT], hand.rig.motors[Finger.RIGHT]
    target = obs.theta_left_rad + math.radians(3)
    hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(target, 0.2), FingerCommand.squeeze()),
              STEP)
    cal_l, cal_r = cfg.calibration.left, cfg.calibration.right
    assert left.get(dxl.GOAL_POSITION) == cal_l.ticks(target)
    assert left.get(dxl.GOAL_CURRENT) == dxl.current_units(1.0)
    motor_rad_s = 0.2 * abs(cal_l.ticks_per_rad) * 2 * math.pi / 4096
    assert left.get(dxl.PROFILE_VELOCITY) == dxl.velocity_units(motor_rad_s)
    squeeze_goal = cal_r.theta_rad(right.get(dxl.GOAL_POSITION))
    assert squeeze_goal - obs.theta_right_rad == pytest.approx(SQUEEZE_MARGIN_RAD, abs=0.01)  # closing: theta_R up
    assert right.get(dxl.GOAL_CURRENT) == dxl.current_units(0.48)
    assert hand.rig.drive(Finger.LEFT).drive.value == "position"
    assert hand.rig.drive(Finger.RIGHT).drive.value == "squeeze"
    held = hand.step(Command(Friction.HIGH, Friction.LOW), STEP)
    goal = left.get(dxl.GOAL_POSITION)
    assert left.get(dxl.GOAL_CURRENT) == HOLD_UNITS
    assert abs(cal_l.theta_rad(goal) - held.theta_left_rad) < math.radians(1)
    hand.step(Command(Friction.HIGH, Friction.LOW), STEP)
    assert left.get(dxl.GOAL_POSITION) == goal  # a hold keeps the position it began at
    assert hand.rig.drive(Finger.LEFT).drive.value == "hold"


def test_a_target_beyond_the_joint_range_is_clamped_and_ends_in_a_joint_limit() -> None:
    config = HandConfig(motor_baud=1_000_000, left_range_deg=(42.5, 92.0))  # the finger starts near 89 deg
    hand = make_emulated_hand(FIG5, Faults.none(), config=config, seed=3, latency_ms=20.0)
    with hand:
        hand.reset(0)
        hand.step(Command(Friction.HIGH, Friction.LOW), 0.6)
        for _ in range(100):
            obs = hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(math.radians(100)),
                                    FingerCommand.squeeze()), STEP)
            if obs.fault is not None:
                break
        assert hand.rig.motors[Finger.LEFT].get(dxl.GOAL_POSITION) == config.calibration.left.ticks(math.radians(92))
    assert obs.fault is Fault.JOINT_LIMIT
    assert obs.message == "the left finger stopped at its joint limit 92.0 deg"
    assert math.degrees(obs.theta_left_rad) == pytest.approx(92.0, abs=0.5)


def test_step_waits_until_the_duration_since_the_previous_step_and_counts_traffic(hand: EmulatedHand) -> None:
    obs = hand.reset(0)
    assert obs.t_s == 0.0
    times = [hand.step(SAFE, 0.05).t_s for _ in range(4)]
    assert times == pytest.approx([0.05, 0.10, 0.15, 0.20])
    hand.rig.clock.sleep(0.02)  # the host was busy for 20 ms: the next step only waits the rest
    assert hand.step(SAFE, 0.05).t_s == pytest.approx(0.25)
    counters = hand.counters()
    assert counters["bus_packets_sent"] > 10 and counters["friction_packets_sent"] >= 5
    assert counters["bus_packets_received"] <= counters["bus_packets_sent"]


def test_a_friction_change_that_would_drop_the_object_is_refused_before_anything_is_sent(hand: EmulatedHand) -> None:
    hand.reset(0)
    before = hand.counters()
    with pytest.raises(ConfigError, match="low, low"):
        hand.step(Command(Friction.LOW, Friction.LOW), STEP)
    assert hand.counters() == before


def test_close_leaves_both_surfaces_high_and_both_motors_holding(hand: EmulatedHand) -> None:
    hand.reset(0)
    for _ in range(10):
        hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(1.7), FingerCommand.squeeze()), STEP)
    hand.close()
    assert hand.rig.servos.commanded == (Friction.HIGH, Friction.HIGH)
    for motor in hand.rig.motors.values():
        assert motor.torque and motor.get(dxl.GOAL_CURRENT) == HOLD_UNITS
        assert abs(motor.get(dxl.GOAL_POSITION) - motor.get(dxl.PRESENT_POSITION)) <= 3
        assert motor.get(dxl.BUS_WATCHDOG) == 0  # disarmed on the way out
    with pytest.raises(HandStateError):
        hand.step(SAFE, STEP)


def test_a_silent_host_trips_the_watchdog_and_the_next_step_reports_it(hand: EmulatedHand) -> None:
    hand.reset(0)
    hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(1.7), FingerCommand.squeeze()), STEP)
    hand.rig.clock.sleep(0.5)  # no packet for 500 ms > the 100 ms watchdog
    left = hand.rig.motors[Finger.LEFT]
    assert left.watchdog_tripped and left.get(dxl.GOAL_POSITION) == left.get(dxl.PRESENT_POSITION)
    assert hand.rig.drive(Finger.LEFT).drive.value == "hold"  # the motor stopped
    obs = hand.step(SAFE, STEP)
    assert obs.fault is Fault.COMMUNICATION and "bus watchdog stopped the motor" in obs.message


def test_a_wrong_model_number_fails_open_naming_the_motor() -> None:
    config = HandConfig(motor_baud=1_000_000, left=MotorConfig(20, model_number=1030))
    hand = make_emulated_hand(FIG5, Faults.none(), config=config)
    hand.rig.motors[Finger.LEFT].set(dxl.MODEL_NUMBER, 1020)
    with pytest.raises(ConfigError, match=r"expected the left motor \(ID 20\) to be a XM430-W210 \(model 1030\), "
                                          r"found XM430-W350 \(model 1020\)"):
        hand.open()
    assert not hand.rig.motors[Finger.LEFT].torque  # nothing was switched on


def test_the_emulated_hand_is_repeatable_for_a_seed_and_retries_change_only_the_counters() -> None:
    def trace(seed: int, link: LinkFaults | None = None) -> list[tuple[float, float, float]]:
        hand = make_emulated_hand(FIG5, Faults(), seed=seed, rig_faults=RigFaults(motor_link=link or LinkFaults()),
                                  latency_ms=20.0)
        with hand:
            obs = hand.reset(seed)
            out = [(obs.t_s, obs.theta_left_rad, obs.theta_right_rad)]
            hand.step(Command(Friction.HIGH, Friction.LOW), 0.6)
            for _ in range(30):
                obs = hand.step(Command(Friction.HIGH, Friction.LOW, FingerCommand.position(1.7),
                                        FingerCommand.squeeze()), STEP)
                out.append((obs.t_s, obs.theta_left_rad, obs.theta_right_rad))
        return out

    first = trace(5)
    assert first == trace(5)
    assert first != trace(6)
    assert first == trace(5, LinkFaults(drop_rate=0.2, corrupt_rate=0.1))  # lost replies are read again


def test_the_emulated_encoders_carry_the_simulators_calibration_error_for_the_same_seed() -> None:
    from dataclasses import replace

    from vfopt.sim import SimHand

    drift = replace(Faults.none(), encoder_offset_std_rad=math.radians(0.5), encoder_drift_std_rad_s=math.radians(0.05))
    seed = 7
    with SimHand(FIG5, drift) as sim:
        expected = sim.reset(seed)
        truth = sim.true_state()
    hand = make_emulated_hand(FIG5, drift, seed=seed, latency_ms=20.0)
    with hand:
        obs = hand.reset(seed)
    tick = 2.0 * math.pi / 4096 / 0.5  # one tick of finger angle is well under 0.2 deg on the default calibration
    for measured, wanted, true in ((obs.theta_left_rad, expected.theta_left_rad, truth.left.theta_rad),
                                   (obs.theta_right_rad, expected.theta_right_rad, truth.right.theta_rad)):
        assert abs(wanted - true) > math.radians(0.05)  # the seed draws a visible error ...
        assert measured == pytest.approx(wanted, abs=tick)  # ... and the emulated encoders read it too
