"""The simulated plant: the true closed chain, its modes and its faults (vfopt/sim/plant.py, hand.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vfopt.backends import SAFE, SQUEEZE_CURRENT_A, Command, Drive, Fault, FingerCommand, Observation
from vfopt.errors import ConfigError, VfoptError
from vfopt.model import FingerState, KinematicModel, Mode, Rectangle
from vfopt.model.contact import pad_gaps
from vfopt.model.state import Friction
from vfopt.problem import Problem
from vfopt.sim import Faults, SimHand

DT = 1.0 / 30.0
HL, LH, HH = (Friction.HIGH, Friction.LOW), (Friction.LOW, Friction.HIGH), (Friction.HIGH, Friction.HIGH)
IDEAL = Faults.none()


START = FingerState(0.09, 0.10, 0)


def problem(start: FingerState = START, true_side: float = 0.025) -> Problem:
    true = KinematicModel(obj=Rectangle.square(true_side))
    return Problem(start, FingerState(0.12, 0.12, 0), model=KinematicModel(), true_model=true)


def switch(hand: SimHand, friction: tuple[Friction, Friction], limit_s: float = 3.0) -> Observation:
    command = Command(*friction)
    obs = hand.step(command, DT)
    waited = DT
    while obs.friction != friction and waited < limit_s:
        obs = hand.step(command, DT)
        waited += DT
    assert obs.friction == friction
    return hand.step(command, 0.2)  # let the servos finish (jitter)


def drive(hand: SimHand, friction: tuple[Friction, Friction], left: FingerCommand, right: FingerCommand,
          seconds: float = 3.0) -> Observation:
    command = Command(*friction, left, right)
    obs = hand.step(command, DT)
    for _ in range(round(seconds / DT)):
        obs = hand.step(command, DT)
        if obs.fault is not None or not (obs.moving_left or obs.moving_right):
            break
    return obs


def test_slide_on_right_follows_the_true_chain_with_the_left_contact_fixed() -> None:
    p = problem()
    with SimHand(p, IDEAL) as hand:
        hand.reset(0)
        obs = switch(hand, HL)
        target = obs.theta_left_rad + math.radians(8)
        obs = drive(hand, HL, FingerCommand.position(target), FingerCommand.squeeze())
        plant = hand.true_state()
        assert obs.fault is None and obs.theta_left_rad == pytest.approx(target, abs=1e-9)
        assert plant.state.d_left_m == pytest.approx(0.09, abs=1e-12)  # no slip: the sticking contact stays
        assert plant.state.d_right_m > 0.10 + 0.005  # opening the left slides the object up the right finger
        config = p.true_model.configuration(plant.state, Mode.SLIDE_RIGHT)
        assert plant.left.theta_rad == pytest.approx(config.theta_left_rad, abs=1e-9)
        assert plant.right.theta_rad == pytest.approx(config.theta_right_rad, abs=1e-9)
        assert hand.true_pose().x_m == pytest.approx(config.object.x_m, abs=1e-12)


def test_the_plant_uses_the_true_geometry_not_the_believed_one() -> None:
    p = problem(true_side=0.025)
    believed = replace(p, true_model=KinematicModel(obj=Rectangle.square(0.02)))
    poses = []
    for q in (p, believed):
        with SimHand(q, IDEAL) as hand:
            hand.reset(0)
            poses.append(hand.true_pose())
    assert poses[0] == p.true_model.configuration(p.start, Mode.SLIDE_RIGHT).object
    assert poses[0].distance_to(poses[1]) > 0.001


def test_changing_the_held_finger_reseats_the_object_on_the_other_chain() -> None:
    p = problem()
    with SimHand(p, IDEAL) as hand:
        hand.reset(0)
        switch(hand, HH)
        switch(hand, LH)
        plant = hand.true_state()
        assert plant.seat is Mode.SLIDE_LEFT
        config = p.true_model.configuration(p.start, Mode.SLIDE_LEFT)
        assert hand.true_pose().x_m == pytest.approx(config.object.x_m, abs=1e-12)
        gaps = pad_gaps(p.true_model.hand, p.true_model.obj, plant.left.theta_rad, plant.right.theta_rad,
                        plant.pose.x_m, plant.pose.y_m, plant.pose.yaw_rad)
        assert float(gaps.residual("right")) < 1e-9


@pytest.mark.parametrize(("held", "other"), [(HL, LH), (LH, HL)], ids=["hl-to-lh", "lh-to-hl"])
def test_a_direct_swap_of_the_held_finger_and_low_low_are_refused(held, other) -> None:  # type: ignore[no-untyped-def]
    """Both directions of the swap drop the object on the real hand; a refused command changes nothing."""
    with SimHand(problem(), IDEAL) as hand:
        hand.reset(0)
        switch(hand, held)
        before = hand.true_state()
        found = rf"found \{{{held[0].value}, {held[1].value}\}} -> \{{{other[0].value}, {other[1].value}\}}"
        with pytest.raises(ConfigError, match=r"through \{high, high\}, " + found):
            hand.step(Command(*other), DT)
        with pytest.raises(ConfigError, match=r"\{low, low\}"):
            hand.step(Command(Friction.LOW, Friction.LOW), DT)
        assert hand.true_state() == before  # neither refused command reached the plant
        obs = hand.step(Command(*held), DT)
        assert obs.friction == held and hand.true_state().friction == held
        switch(hand, HH)
        switch(hand, other)  # the same change through {high, high} is accepted


def crept_and_slid(faults: Faults, seed: int = 0) -> tuple[float, float]:
    """(d_L - 0.09, d_R - 0.10) after the left finger opens 8 deg on {high, low} from START, the right squeezing."""
    with SimHand(problem(), faults) as hand:
        hand.reset(seed)
        obs = switch(hand, HL)
        drive(hand, HL, FingerCommand.position(obs.theta_left_rad + math.radians(8)), FingerCommand.squeeze())
        plant = hand.true_state()
    return plant.state.d_left_m - 0.09, plant.state.d_right_m - 0.10


def test_slip_creeps_the_sticking_contact_by_the_configured_fraction() -> None:
    crept, slid = crept_and_slid(replace(IDEAL, slip_bias=0.05))
    assert crept == pytest.approx(0.05 * slid, rel=0.05)


@pytest.mark.parametrize("bias", [-0.6, -0.2, 0.3])
def test_the_creep_is_the_configured_fraction_of_the_slide_it_really_makes(bias: float) -> None:
    """The creep also moves the sliding contact (the driver's angle is fixed): the ratio of the two is still
    slip_bias. Sized on the slide without slip, -0.6 made -1.49 (kappa / (1 + kappa J), J near 1)."""
    crept, slid = crept_and_slid(replace(IDEAL, slip_bias=bias))
    assert abs(slid) > 0.003  # a slide the ratio means something for (6.5 mm without slip)
    assert crept / slid == pytest.approx(bias, rel=0.03)


def test_the_creep_noise_averages_out_to_the_configured_fraction_over_a_slide() -> None:
    """Over a slide the creep per unit of slide is slip_bias, give or take the noise (12 seeds: about -0.39 +-
    0.08 each). Noise on the real slide's share would bias it (-0.26), sized on the slide without slip -0.65."""
    faults = replace(IDEAL, slip_bias=-0.4, slip_std=0.4)
    ratios = [crept / slid for crept, slid in (crept_and_slid(faults, seed) for seed in range(12))]
    assert float(np.mean(ratios)) == pytest.approx(-0.4, abs=0.07)
    assert float(np.std(ratios)) > 0.02  # the noise is there


def test_a_weaker_squeeze_slips_more_and_too_weak_drops_the_object() -> None:
    faults = replace(IDEAL, slip_bias=0.05, grip_min=0.3)
    creep = {}
    for share in (1.0, 0.5):
        with SimHand(problem(), faults) as hand:
            hand.reset(0)
            obs = switch(hand, HL)
            drive(hand, HL, FingerCommand.position(obs.theta_left_rad + math.radians(8)),
                  FingerCommand.squeeze(share * SQUEEZE_CURRENT_A))
            plant = hand.true_state()
        creep[share] = (plant.state.d_left_m - 0.09) / (plant.state.d_right_m - 0.10)
    assert creep[1.0] == pytest.approx(0.05, rel=0.05)
    assert 1.6 < creep[0.5] / creep[1.0] < 2.2  # half the normal force: about twice the creep per step
    with SimHand(problem(), faults) as hand:
        hand.reset(0)
        obs = switch(hand, HL)
        obs = drive(hand, HL, FingerCommand.position(obs.theta_left_rad + math.radians(8)),
                    FingerCommand.squeeze(0.2 * SQUEEZE_CURRENT_A))
    assert obs.fault is Fault.OBJECT_LOST and "too weak to hold" in obs.message


def test_a_position_finger_weaker_than_the_squeeze_does_not_move() -> None:
    with SimHand(problem(), IDEAL) as hand:
        hand.reset(0)
        obs = switch(hand, HL)
        start = obs.theta_left_rad
        weak = FingerCommand(Drive.POSITION, start + math.radians(8), 0.5 * SQUEEZE_CURRENT_A)
        obs = drive(hand, HL, weak, FingerCommand.squeeze())
        assert obs.fault is None and obs.theta_left_rad == pytest.approx(start, abs=1e-6)
        assert hand.true_state().state == START


def test_moves_fall_short_or_overshoot_by_seed() -> None:
    faults = replace(IDEAL, step_scale_std=0.05)
    reached = []
    for seed in range(6):
        with SimHand(problem(), faults) as hand:
            hand.reset(seed)
            obs = switch(hand, HL)
            start = obs.theta_left_rad
            obs = drive(hand, HL, FingerCommand.position(start + math.radians(10)), FingerCommand.squeeze())
            reached.append((obs.theta_left_rad - start) / math.radians(10))
    assert max(reached) > 1.0 > min(reached)  # some short, some over
    assert all(abs(r - 1.0) < 0.25 for r in reached)
    with SimHand(problem(), faults) as hand:  # the same seed, the same move
        hand.reset(0)
        obs = switch(hand, HL)
        start = obs.theta_left_rad
        obs = drive(hand, HL, FingerCommand.position(start + math.radians(10)), FingerCommand.squeeze())
    assert (obs.theta_left_rad - start) / math.radians(10) == pytest.approx(reached[0], abs=1e-12)


def test_encoders_are_noisy_and_quantized() -> None:
    faults = replace(IDEAL, encoder_noise_rad=math.radians(0.05), quantum_rad=2 * math.pi / 4096)
    with SimHand(problem(), faults) as hand:
        hand.reset(3)
        readings = [hand.step(SAFE, DT).theta_left_rad for _ in range(40)]
        true = hand.true_state().left.theta_rad
    ticks = np.array(readings) / (2 * math.pi / 4096)
    assert np.allclose(ticks, np.round(ticks))
    assert len(set(readings)) > 1
    assert abs(np.mean(readings) - true) < math.radians(0.05)


def test_a_friction_switch_delay_moves_the_finger_under_the_old_friction() -> None:
    faults = replace(IDEAL, switch_delay_s=0.4)
    p = problem()
    with SimHand(p, faults) as hand:
        hand.reset(0)
        hand.step(Command(*HL), 1.5)  # long enough for the late servos
        assert hand.true_state().friction == HL
        command = Command(*HH)
        started = hand.step(command, DT).t_s - DT
        obs = hand.step(command, DT)
        while obs.friction != HH:
            obs = hand.step(command, DT)
        assert hand.true_state().friction == HL  # reported {high, high}, still {high, low} in fact
        assert obs.t_s - started == pytest.approx(p.limits.friction_switch_s, abs=DT + 1e-9)
        left = FingerCommand.position(obs.theta_left_rad + math.radians(3))
        obs = hand.step(Command(*HH, left, FingerCommand.squeeze()), 0.2)
        assert hand.true_state().state.d_right_m > 0.10  # it slid, which {high, high} would not have allowed


def test_a_position_target_beyond_the_joint_limit_stops_the_finger_there_with_a_fault() -> None:
    p = problem()
    limit = p.true_model.hand.left_range.max_rad
    with SimHand(p, IDEAL) as hand:
        hand.reset(0)
        switch(hand, HL)
        obs = drive(hand, HL, FingerCommand.position(limit + 0.3), FingerCommand.squeeze(), seconds=8)
    assert obs.fault in (Fault.JOINT_LIMIT, Fault.TRAVEL_LIMIT)
    if obs.fault is Fault.JOINT_LIMIT:
        assert "joint limit" in obs.message
    assert not obs.moving_left


def test_the_end_of_travel_is_a_fault() -> None:
    p = problem(start=FingerState(0.11, 0.125, 0))
    with SimHand(p, IDEAL) as hand:
        hand.reset(0)
        obs = switch(hand, HL)
        obs = drive(hand, HL, FingerCommand.position(obs.theta_left_rad + 0.4), FingerCommand.squeeze(), seconds=6)
    assert obs.fault is Fault.TRAVEL_LIMIT
    assert "end of the right finger's travel" in obs.message


@pytest.mark.parametrize("ccw", [True, False])
def test_a_roll_turns_the_object_a_quarter_and_shifts_the_contacts(ccw: bool) -> None:
    start = FingerState(0.083, 0.119, 0) if ccw else FingerState(0.119, 0.083, 0)
    p = problem(start=start)
    seat_friction = HL if ccw else LH
    with SimHand(p, IDEAL) as hand:
        hand.reset(0)
        if not ccw:
            switch(hand, HH)
        switch(hand, seat_friction)
        obs = switch(hand, HH)
        driver_angle = obs.theta_right_rad if ccw else obs.theta_left_rad
        target = driver_angle - 2.0 if ccw else driver_angle + 2.0
        command = FingerCommand.position(target)
        if ccw:
            obs = drive(hand, HH, FingerCommand.squeeze(), command, seconds=8)
        else:
            obs = drive(hand, HH, command, FingerCommand.squeeze(), seconds=8)
        plant = hand.true_state()
    assert obs.fault is None
    end = p.true_model.roll_end(start, ccw)
    assert plant.state == end  # (d_L + w, d_R - w, k + 1) for CCW, the mirror for CW
    assert plant.rolled and not (obs.moving_left or obs.moving_right)  # wedged: the driver is blocked


def test_a_roll_needs_its_seat_and_its_driver() -> None:
    with SimHand(problem(start=FingerState(0.083, 0.119, 0)), IDEAL) as hand:
        hand.reset(0)
        obs = switch(hand, HH)  # seated flush on the left pad: only a CCW roll (right finger) applies
        before = hand.true_state().state
        obs = drive(hand, HH, FingerCommand.position(obs.theta_left_rad + 0.3), FingerCommand.squeeze(), seconds=1)
        assert hand.true_state().state == before and hand.true_state().left.blocked


def test_stepping_out_of_order_raises() -> None:
    hand = SimHand(problem(), IDEAL)
    with pytest.raises(VfoptError, match="not open"):
        hand.step(SAFE, DT)
    with hand:
        hand.reset(0)
        with pytest.raises(ConfigError, match="duration"):
            hand.step(SAFE, 0.0)
    with pytest.raises(VfoptError):
        hand.step(SAFE, DT)


@pytest.mark.parametrize(("faults", "period"), [("default", True), ("default", False), ("hardware", True),
                                                 ("hardware", False), ("none", True)])
def test_a_seeded_episode_is_the_same_to_the_bit_as_with_the_plant_before(faults: str, period: bool,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The period built with constructors (plant.py's _evolved, _moved, _driven; motors kept when unchanged) and
    the encoders read with floats give exactly the observations, rewards and true states of the replace-based
    plant and the numpy readings they replaced (plant_before.py), over seeded random actions of the environment."""
    from plant_before import PlantBefore, observe_before

    from vfopt.envs.hand_env import VFHandEnv
    from vfopt.envs.problems import RandomProblems
    from vfopt.sim import hand as hand_module

    def episode() -> list[str]:
        env = VFHandEnv(RandomProblems(count=3, seed=4), perception="mocap", faults=faults, period=period,
                        max_steps=300 if period else 12)
        env.action_space.seed(3)
        obs, _ = env.reset(seed=21)
        trace = [repr(obs)]
        for _ in range(700 if period else 40):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert env._hand is not None
            trace.append(repr((obs, reward.hex(), terminated, truncated, info, env._hand.true_state())))
            if terminated or truncated:
                trace.append(repr(env.reset()[0]))
        return trace

    now = episode()
    monkeypatch.setattr(hand_module, "Plant", PlantBefore)
    monkeypatch.setattr(hand_module.SimHand, "_observe", observe_before)
    before = episode()
    assert len(now) == len(before)
    for i, (a, b) in enumerate(zip(now, before)):
        assert a == b, f"step {i} differs"
    assert any("right_slide" in t for t in now) and any("rotate" in t for t in now)  # the slides and rolls ran


def test_the_constructor_built_states_keep_every_field() -> None:
    """_evolved, _moved and _driven name every field of PlantState and Motor: one added later must be added there."""
    from dataclasses import fields

    from vfopt.model.state import ObjectPose
    from vfopt.sim.chain import roll_table
    from vfopt.sim.plant import Motor, PlantState, _driven, _evolved, _moved

    motor = Motor(1.1, 0.2, Drive.POSITION, 1.3, 1.4, True, True, 0.5, 1.2)
    assert all(getattr(motor, f.name) != f.default for f in fields(Motor))  # no field left at its default
    assert _moved(motor, 0.9) == replace(motor, theta_rad=0.9)
    assert _driven(motor, 0.9, -0.3) == replace(motor, theta_rad=0.9, velocity_rad_s=-0.3, blocked=False)
    model = KinematicModel()
    ps = PlantState(2.0, START, Mode.SLIDE_LEFT, motor, replace(motor, theta_rad=2.0), ObjectPose(0.01, 0.1, 0.2),
                    HL, LH, HH, 3.0, 4.0, roll_table(model.hand, model.obj, START, True), 0.3, True, Fault.JOINT_LIMIT,
                    "m", (0.1, 0.2), (0.3, 0.4))
    assert all(getattr(ps, f.name) != f.default for f in fields(PlantState))
    assert repr(_evolved(ps)) == repr(ps)
    changes = {"t_s": 5.0, "state": FingerState(0.1, 0.11, 1), "left": _moved(motor, 0.1),
               "right": _moved(motor, 0.2), "pose": ObjectPose(0.0, 0.1, 0.0), "reported": LH}
    for name, value in changes.items():
        assert repr(_evolved(ps, **{name: value})) == repr(replace(ps, **{name: value}))
