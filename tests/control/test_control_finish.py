"""The last approach (vfopt/control/finish.py): where a slide along the seat's chain ends, creep included,
and how far from the goal it keeps deciding after a re-seat."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vfopt.control.estimate import SizeEstimate
from vfopt.control.finish import AFTER_TRY, finish_step, goal_on, goal_pose, nearest_end
from vfopt.control.ibvs import IbvsParams
from vfopt.control.servo import Servo
from vfopt.control.servo_state import Measurement, Phase, ServoState
from vfopt.control.slides import sliding_d, sticking_d, with_sliding_d
from vfopt.model import FingerState, Mode
from vfopt.model.state import Friction
from vfopt.problem import load_problem

FIG5 = load_problem("problems/fig5.toml")
X = Mode.SLIDE_RIGHT


def _servo() -> Servo:
    return Servo.for_problem(FIG5, IbvsParams())


def _measured(servo: Servo, here: FingerState, creep: float = 0.0) -> Measurement:
    core = servo.core
    pose = core.model.configuration(here, X).object
    chain = core.model.chain(here, X)
    return Measurement(0.0, pose, core.features_of(pose), here.quarter_turns % 4, X, here,
                       float(chain.theta_left), float(chain.theta_right), creep=creep)


def _state(servo: Servo, tries: int = 0) -> ServoState:
    return ServoState(Phase.MEASURE, (Friction.HIGH, Friction.LOW), X, 0.0, iteration=30, best_iteration=10,
                      size=SizeEstimate(servo.core.model.obj), finish_tries=tries)


def test_the_nearest_end_counts_the_creep_of_the_slide() -> None:
    """On the goal's sticking coordinate, 2 mm away along the slide (4.4 mm from the goal pose): without
    creep the slide ends on the goal; with kappa = -0.4 the sticking contact creeps 0.8 mm on the way,
    so the goal state itself is no longer the nearest end, and the distance says how far off the
    nearest one stays."""
    servo = _servo()
    core = servo.core
    g_x = goal_on(core, X)
    assert g_x is not None
    here = with_sliding_d(g_x, X, sliding_d(g_x, X) - 0.002)
    pose = goal_pose(core)
    still = nearest_end(core, here, X, 0.0, pose, g_x)
    assert still is not None
    assert still[1] < 1e-4 and abs(sliding_d(still[0], X) - sliding_d(g_x, X)) < 1.5e-4
    crept = nearest_end(core, here, X, -0.4, pose, g_x)
    assert crept is not None
    end, miss = crept
    assert miss > 3e-4  # the slide cannot take the crept contact back onto the goal
    assert abs(sticking_d(end, X) - (sticking_d(here, X) - 0.4 * (sliding_d(end, X) - sliding_d(here, X)))) < 1e-12
    at_goal_state = core.model.configuration(with_sliding_d(here, X, sliding_d(g_x, X), -0.4), X).object
    assert miss < at_goal_state.distance_to(pose)  # nearer than sliding to the goal's own coordinate


def test_a_slide_the_creep_would_carry_off_the_goal_is_not_taken_as_the_last_one() -> None:
    """The sticking contact on the goal's, the slide to the goal 2 mm long: with no creep the last
    approach slides along the seat's chain onto the goal; with kappa = -0.4 that slide would leave the
    pose further off than the 0.5 mm tolerance, so it readies a re-seat instead (a slide along the
    seat's chain toward the re-seat's aim, or the re-seat itself), not that slide."""
    servo = _servo()
    core = servo.core
    g_x = goal_on(core, X)
    assert g_x is not None
    here = with_sliding_d(g_x, X, sliding_d(g_x, X) - 0.002)
    plain = finish_step(core, _state(servo), _measured(servo, here))
    assert plain is not None and plain.motion is not None and plain.motion.mode is X
    assert plain.motion.driver is not None
    m = _measured(servo, here, creep=-0.4)
    crept = finish_step(core, _state(servo), m)
    assert crept is not None and crept.motion is not None
    onto_goal = core.slide_to(m, g_x, X, goal=True)
    assert onto_goal is not None and abs(onto_goal[1]) > 0.0019  # the slide was possible ...
    assert crept.motion != onto_goal[0]  # ... and not taken


def test_after_a_re_seat_the_last_approach_decides_further_out() -> None:
    """A re-seat onto the other chain may land the object further than finish_m from the goal (the other
    chain's slide reaches it from there): before any try the law decides there; after one the last
    approach still does."""
    servo = _servo()
    core = servo.core
    g_x = goal_on(core, X)
    assert g_x is not None
    reach = core.params.finish_m
    pose = goal_pose(core)
    here = None
    for offset in (0.005, 0.006, 0.007, -0.005, -0.006, -0.007):
        candidate = with_sliding_d(g_x, X, sliding_d(g_x, X) + offset)
        if not core.model.is_feasible(candidate, X):
            continue
        away = core.model.configuration(candidate, X).object.distance_to(pose)
        if reach < away < AFTER_TRY * reach:
            here = candidate
            break
    assert here is not None
    assert finish_step(core, _state(servo), _measured(servo, here)) is None
    decided = finish_step(core, _state(servo, tries=1), _measured(servo, here))
    assert decided is not None and decided.motion is not None and decided.motion.mode is X


def test_a_goal_on_one_chain_only_is_tried_with_two_re_seats(monkeypatch: pytest.MonkeyPatch) -> None:
    """A goal near a limit may have a state on one chain only. On that chain, with the sticking contact
    3 mm off, the last approach re-seats onto the other chain where the object is (the law had wandered
    for minutes there: set H's replan pair 28 hit the iteration cap); on the other chain it aims the
    re-seat back onto the goal's chain."""
    import vfopt.control.finish as finish

    servo = _servo()
    core = servo.core
    g_x = goal_on(core, X)
    assert g_x is not None
    only_x = finish.goal_on
    monkeypatch.setattr(finish, "goal_on", lambda c, chain: only_x(c, chain) if chain is X else None)
    here = FingerState(g_x.d_left_m + 0.003, g_x.d_right_m, g_x.quarter_turns)  # 3 mm off in the sticking one
    decided = finish_step(core, _state(servo), _measured(servo, here))
    assert decided is not None and decided.motion is not None
    assert decided.motion.mode is Mode.SLIDE_LEFT and decided.motion.driver is None  # the re-seat itself
    assert decided.state.finish_tries == 1
    y = Mode.SLIDE_LEFT
    pose = core.model.configuration(here, y).object
    chain = core.model.chain(here, y)
    on_y = Measurement(0.0, pose, core.features_of(pose), here.quarter_turns % 4, y, here,
                       float(chain.theta_left), float(chain.theta_right))
    back = finish_step(core, replace(_state(servo, tries=1), seat=y), on_y)
    assert back is not None and back.motion is not None and back.motion.mode is y  # readying the way back


def test_where_the_aimed_re_seat_is_not_safe_the_nearest_safe_aim_is_tried(monkeypatch: pytest.MonkeyPatch) -> None:
    """The sticking contact 3 mm off the goal's: the last approach slides along the seat's chain to where
    a re-seat lands the other chain's sticking contact on its goal's. Where the re-seat there would not be
    safe, it aims 0.5 mm short of it, where it is (the law, which decided there before, re-seats unaimed);
    where none near it is, the law decides."""
    import vfopt.control.finish as finish

    servo = _servo()
    core = servo.core
    g_x, g_y = goal_on(core, X), goal_on(core, Mode.SLIDE_LEFT)
    assert g_x is not None and g_y is not None
    here = FingerState(g_x.d_left_m + 0.003, g_x.d_right_m + 0.002, g_x.quarter_turns)  # 3.3 mm from the goal
    m = _measured(servo, here)
    best = sticking_d(g_y, Mode.SLIDE_LEFT)  # (no creep: the aim is the goal's own coordinate)
    aimed = finish_step(core, _state(servo), m)
    assert aimed is not None and aimed.motion is not None and aimed.motion.mode is X
    seen: list[float] = []

    def safe_off_the_aim(core_: object, state: object, m_: object, at: FingerState, chain: Mode,
                         here: object = None) -> bool:
        seen.append(sliding_d(at, X))
        return abs(sliding_d(at, X) - best) > 0.0004

    monkeypatch.setattr(finish, "_reseat_ok", safe_off_the_aim)
    shifted = finish_step(core, _state(servo), m)
    assert shifted is not None and shifted.motion is not None and shifted.motion.mode is X
    assert shifted.motion != aimed.motion
    assert seen[:2] == [pytest.approx(best), pytest.approx(best - 0.0005)]
    assert core.slide_to(m, with_sliding_d(here, X, best - 0.0005), X, goal=True) is not None
    assert shifted.motion == core.slide_to(m, with_sliding_d(here, X, best - 0.0005), X, goal=True)[0]
    monkeypatch.setattr(finish, "_reseat_ok", lambda *args: False)
    assert finish_step(core, _state(servo), m) is None


def test_the_goal_on_each_chain_is_memoised_in_the_core() -> None:
    """goal_on and goal_pose are pure functions of the core's model and goal: computed once per core (the last
    approach asks for both chains every decision), the same values as computed afresh, None memoised too."""
    from vfopt.control import finish

    servo = _servo()
    core = servo.core
    calls: list[tuple[object, ...]] = []
    assert core.memoised(("test key",), lambda: calls.append(("a",)) or None) is None
    assert core.memoised(("test key",), lambda: calls.append(("b",)) or 1) is None  # the memoised None
    assert calls == [("a",)]
    for chain in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
        first = goal_on(core, chain)
        assert goal_on(core, chain) is first
        assert first == finish._goal_on(core, chain)
    assert goal_pose(core) is goal_pose(core)
    assert goal_pose(core) == finish._goal_pose(core)
    other = _servo().core  # a core of its own computes its own
    assert goal_on(other, X) == goal_on(core, X) and goal_on(other, X) is not goal_on(core, X)


def test_the_reseat_checks_angles_are_the_models_chain() -> None:
    """_reseat_ok predicts the encoders from the seat's chain angles as floats (finish._angles): the doubles of
    core.model.chain, on either chain, where it closes and where it does not."""
    from vfopt.control import finish

    core = _servo().core
    rng = np.random.default_rng(8)
    for _ in range(300):
        state = FingerState(float(rng.uniform(0.05, 0.15)), float(rng.uniform(0.05, 0.15)), int(rng.integers(4)))
        for chain in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT):
            sol = core.model.chain(state, chain)
            got = finish._angles(core, state, chain)
            want = (float(sol.theta_left), float(sol.theta_right))
            assert all(a == b or (a != a and b != b) for a, b in zip(got, want)), (state, chain)
