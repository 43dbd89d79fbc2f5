"""The Gymnasium environment: Gymnasium's own checker, seeding, a random policy, bad input."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import vfopt.gym  # noqa: E402
from vfopt.backends import Command, Drive, Observation, check_friction_change  # noqa: E402
from vfopt.envs.hand_env import VFHandEnv  # noqa: E402
from vfopt.envs.problems import RandomProblems  # noqa: E402
from vfopt.envs.reward import RewardWeights  # noqa: E402
from vfopt.execution import count_switches  # noqa: E402
from vfopt.model.state import Friction  # noqa: E402
from vfopt.sim import Faults, SimHand  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIG5 = str(ROOT / "problems" / "fig5.toml")
TASK2 = str(ROOT / "problems" / "table2_task2.toml")
IDS = (vfopt.gym.DISCRETE_ID, vfopt.gym.CONTINUOUS_ID, vfopt.gym.PERIOD_ID)


def make(env_id: str = vfopt.gym.DISCRETE_ID, **kwargs: Any) -> Any:
    kwargs.setdefault("problems", FIG5)
    kwargs.setdefault("perception", "mocap")
    return gymnasium.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("options", [{"perception": "mocap"}, {"perception": "camera", "frame": True}])
def test_gymnasiums_checker_passes_without_a_warning(env_id: str, options: dict[str, Any]) -> None:
    env = make(env_id, **options)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning fails the test
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def rollout(env: Any, seed: int, actions: list[Any]) -> list[tuple[Any, ...]]:
    obs, _ = env.reset(seed=seed)
    trace: list[tuple[Any, ...]] = [tuple(np.asarray(v).tobytes() for v in obs.values())]
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        trace.append((*(np.asarray(v).tobytes() for v in obs.values()), reward, terminated, truncated))
        if terminated or truncated:
            break
    return trace


@pytest.mark.parametrize("env_id", IDS)
def test_the_same_seed_and_actions_give_the_same_episode_and_another_seed_another(env_id: str) -> None:
    env = make(env_id, perception="camera", frame=True, problems=RandomProblems(count=3, seed=5))
    env.action_space.seed(1)
    actions = [env.action_space.sample() for _ in range(12)]
    first = rollout(env, 7, actions)
    rollout(env, 99, actions)  # something else in between
    assert rollout(env, 7, actions) == first
    assert rollout(env, 8, actions) != first


def test_reset_with_a_seed_reproduces_the_problem_and_the_case_option_picks_one() -> None:
    env = make(problems=RandomProblems(count=4, seed=2)).unwrapped
    names = {env.reset(seed=s)[1]["problem"] for s in range(12)}
    assert len(names) > 1 and names <= {f"random4-seed2-{i}" for i in range(1, 5)}
    assert env.reset(seed=3)[1]["problem"] == env.reset(seed=3)[1]["problem"]
    assert env.reset(seed=3, options={"case": 2})[1]["problem"] == "random4-seed2-2"
    set_case = make(problems=TASK2, case=3).unwrapped
    assert {set_case.reset(seed=s)[1]["problem"] for s in range(4)} == {"table2_task2-3"}


class RecordingHand(SimHand):
    """The simulator, keeping every command and the observation it was sent after."""

    sent: ClassVar[list[tuple[Observation | None, Command]]] = []

    def reset(self, seed: int | None = None) -> Observation:
        self._last: Observation | None = super().reset(seed)
        RecordingHand.sent.append((None, Command()))  # an episode begins {high, high}
        return self._last

    def step(self, command: Command, duration_s: float) -> Observation:
        RecordingHand.sent.append((self._last, command))
        self._last = super().step(command, duration_s)
        return self._last


def friction_rule_breaks(sent: list[tuple[Observation | None, Command]]) -> list[str]:
    """What breaks the rules: an unsafe friction change, or a finger driven while a surface switches."""
    broken = []
    commanded = (Friction.HIGH, Friction.HIGH)
    for before, command in sent:
        if before is None:
            commanded = command.friction
            continue
        try:
            check_friction_change(commanded, command.friction)
        except ValueError as exc:
            broken.append(str(exc))
        commanded = command.friction
        driven = Drive.POSITION in (command.left.drive, command.right.drive)
        if driven and before.friction != command.friction:
            broken.append(f"a finger driven while the friction is {before.friction}, commanded {command.friction}")
    return broken


@pytest.mark.parametrize(("env_id", "steps"), [(vfopt.gym.DISCRETE_ID, 300), (vfopt.gym.CONTINUOUS_ID, 120)])
def test_a_random_policy_never_raises_never_breaks_the_friction_rules_and_every_episode_ends(
    env_id: str, steps: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("vfopt.envs.hand_env.SimHand", RecordingHand)
    RecordingHand.sent = []
    env = make(env_id, problems=RandomProblems(count=5, seed=3), max_steps=25, faults="default")
    env.action_space.seed(4)
    env.reset(seed=4)
    endings: list[str] = []
    open_steps = 0
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert math.isfinite(reward)
        open_steps += 1
        if terminated or truncated:
            assert terminated != truncated
            assert info["status"] in (("reached", "fault") if terminated else ("truncated",))
            assert set(info["metrics"]) == {"position_error_m", "orientation_error_deg", "time_s", "path_length_m",
                                            "switches"}
            endings.append(info["status"])
            env.reset()
            open_steps = 0
        assert open_steps < 25  # no episode outlives the step cap
    assert len(endings) >= steps // 25 and "fault" in endings  # random actions do run into limits
    assert len(RecordingHand.sent) > 20 * steps
    assert friction_rule_breaks(RecordingHand.sent) == []


def test_one_period_steps_with_actions_changing_at_random_keep_the_friction_rules(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The period env begins a new motion whenever the action changes, mid-switch or mid-slide."""
    monkeypatch.setattr("vfopt.envs.hand_env.SimHand", RecordingHand)
    RecordingHand.sent = []
    env = make(vfopt.gym.PERIOD_ID, problems=RandomProblems(count=5, seed=3), max_steps=600, faults="default")
    rng = np.random.default_rng(11)
    env.reset(seed=11)
    endings: list[str] = []
    action, left, finished_motions, steps = 0, 0, 0, 2400
    for _ in range(steps):
        if left == 0:  # a new action, held for 1 to 60 periods
            action, left = int(rng.integers(env.action_space.n)), int(rng.integers(1, 61))
        left -= 1
        sent_before = len(RecordingHand.sent)
        _, reward, terminated, truncated, info = env.step(action)
        assert len(RecordingHand.sent) == sent_before + 1  # one control period a step
        assert math.isfinite(reward)
        finished_motions += info["motion_done"]
        if terminated or truncated:
            endings.append(info["status"])
            env.reset()
    assert endings and finished_motions > 0
    assert friction_rule_breaks(RecordingHand.sent) == []


def test_an_action_held_for_its_periods_ends_where_the_whole_action_step_ends() -> None:
    whole = make(problems=FIG5, faults="none")
    period = make(vfopt.gym.PERIOD_ID, problems=FIG5, faults="none")
    slide = next(i for i, a in enumerate(whole.unwrapped.actions) if a.label == "right_slide_up 8 deg")
    whole.reset(seed=2)
    period.reset(seed=2)
    after_whole, *_ = whole.step(slide)
    periods, info = 0, {"motion_done": False}
    while not info["motion_done"]:
        after_period, _, terminated, truncated, info = period.step(slide)
        periods += 1
        assert not (terminated or truncated)
    assert 10 < periods < 200
    np.testing.assert_allclose(after_period["encoders"], after_whole["encoders"], atol=1e-4)
    # the true object (the measurements differ: the noise draws, a frame's latency)
    ends = [env.unwrapped.metrics() for env in (period, whole)]
    assert ends[0].position_error_m == pytest.approx(ends[1].position_error_m, abs=1e-5)
    assert ends[0].orientation_error_deg == pytest.approx(ends[1].orientation_error_deg, abs=0.01)
    assert period.unwrapped.spec.max_episode_steps is None and period.unwrapped.max_steps == 4500


def test_the_friction_rule_check_catches_a_direct_swap() -> None:
    hl, lh = (Friction.HIGH, Friction.LOW), (Friction.LOW, Friction.HIGH)
    obs = Observation(0.0, 1.0, 1.0, *hl)
    assert friction_rule_breaks([(None, Command(*hl)), (obs, Command(*lh))])


@pytest.mark.parametrize(
    ("kwargs", "where", "expected"),
    [
        ({"problems": "problems/no_such_problem.toml"}, "reset", "no_such_problem.toml"),
        ({"problems": TASK2, "case": 9}, "reset", "expected a case from 1 to 5, found 9"),
        ({"step_sizes_deg": (0.5, 75.0)}, "make", "step_sizes_deg: expected step sizes in (0, 60] deg, found 75.0"),
        ({"step_sizes_deg": (0.0,)}, "make", "expected step sizes in (0, 60] deg, found 0.0"),
        ({"max_step_deg": -1}, "make", "max_step_deg: expected a number in (0, 60] deg, found -1"),
        ({"faults": "hardwear"}, "make", "faults: expected a fault set among"),
        ({"perception": "lidar"}, "make", "perception: expected a perception among camera, mocap, found 'lidar'"),
        ({"perception": "mocap", "frame": True}, "make", "frame: expected perception 'camera' for frame=True"),
        ({"problems": 42}, "make", "problems: expected a problem file"),
    ],
)
def test_bad_input_is_a_one_line_value_error_at_make_or_reset(kwargs: dict[str, Any], where: str,
                                                                expected: str) -> None:
    with pytest.raises(ValueError) as caught:
        if where == "make":
            make(**kwargs)
        else:
            env = make(**kwargs)
            env.reset(seed=0)
    message = str(caught.value)
    assert expected in message and "\n" not in message


def test_an_action_outside_the_space_is_a_value_error() -> None:
    env = make()
    env.reset(seed=0)
    n = env.action_space.n
    for bad in (n, -1, 1.5):
        with pytest.raises(ValueError, match="expected"):
            env.unwrapped.step(bad)


def test_the_vectorised_env_steps_and_resets_its_episodes() -> None:
    envs = gymnasium.make_vec(vfopt.gym.DISCRETE_ID, num_envs=2, vectorization_mode="sync", problems=FIG5,
                              perception="mocap", max_steps=4)
    obs, _ = envs.reset(seed=3)
    assert obs["encoders"].shape == (2, 2) and obs["object_to_goal"].shape == (2, 3)
    envs.action_space.seed(3)
    ended = 0
    for _ in range(10):
        obs, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
        assert reward.shape == (2,) and envs.single_observation_space.contains({k: v[0] for k, v in obs.items()})
        ended += int(np.sum(terminated | truncated))
    assert ended >= 2
    envs.close()


def run_scripted(env: VFHandEnv, actions: list[int], seed: int) -> tuple[float, dict[str, Any], float]:
    env.reset(seed=seed)
    start = env.metrics().time_s
    total = 0.0
    info: dict[str, Any] = {}
    for action in actions:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            break
    return total, info, start


def test_each_reward_term_adds_up_to_its_episode_measure() -> None:
    table = VFHandEnv(FIG5, perception="mocap").actions
    labels = [a.label for a in table]
    script = [labels.index(name) for name in ("right_slide_up 8 deg", "left_slide_up 8 deg", "reseat slide_right",
                                              "right_slide_up 2 deg", "measure", "left_slide_down 2 deg")]
    only = {name: 0.0 for name in ("progress_per_m", "switch", "per_second", "reached", "fault")}
    switches = VFHandEnv(FIG5, perception="mocap", reward=RewardWeights(**{**only, "switch": 1.0}),
                         max_steps=len(script))
    total, info, _ = run_scripted(switches, script, seed=1)
    assert info["metrics"]["switches"] >= 3 and total == -info["metrics"]["switches"]
    assert total == -count_switches(tuple(switches._samples))
    timed = VFHandEnv(FIG5, perception="mocap", reward=RewardWeights(**{**only, "per_second": 1.0}),
                      max_steps=len(script))
    total, info, start = run_scripted(timed, script, seed=1)
    assert total == pytest.approx(-(info["metrics"]["time_s"] - start))
    progress = VFHandEnv(FIG5, perception="mocap", reward=RewardWeights(**{**only, "progress_per_m": 1.0}),
                         max_steps=len(script))
    progress.reset(seed=1)
    first = progress._distance
    total, info, _ = run_scripted(progress, script, seed=1)
    assert total == pytest.approx(first - progress._distance) and total > 0.005  # the script moves toward the goal


def test_reaching_the_goal_terminates_with_the_bonus() -> None:
    from vfopt.problem import Problem

    base = VFHandEnv(FIG5).source.problems()[0]
    near = Problem(base.start, base.start, base.model, base.true_model, base.tolerances, base.limits, "at-goal")
    env = VFHandEnv(near, perception="mocap", faults=Faults.none())
    env.reset(seed=0)
    measure = [a.label for a in env.actions].index("measure")
    _, reward, terminated, truncated, info = env.step(measure)
    assert terminated and not truncated and info["status"] == "reached"
    assert reward == pytest.approx(env.weights.reached, abs=0.05)


def test_the_async_vectorised_env_runs_its_copies_in_processes() -> None:
    envs = gymnasium.make_vec(vfopt.gym.DISCRETE_ID, num_envs=2, vectorization_mode="async", problems=FIG5,
                              perception="mocap", max_steps=3)
    try:
        obs, _ = envs.reset(seed=5)
        first = obs["encoders"].copy()
        for _ in range(3):
            obs, reward, _, _, _ = envs.step(np.array([1, 2]))
        assert np.all(np.isfinite(reward)) and not np.array_equal(obs["encoders"], first)
    finally:
        envs.close()


@pytest.mark.parametrize("name", ["default", "none", "hardware"])
def test_every_fault_set_the_simulator_names_runs(name: str) -> None:
    from vfopt.sim.faults import FaultPreset, fault_preset

    assert name in {p.value for p in FaultPreset}
    env = make(faults=name, perception="camera")
    assert env.unwrapped.faults == fault_preset(name)
    env.reset(seed=2)
    _, reward, _, _, info = env.step(5)
    assert math.isfinite(reward) and info["t_s"] > 0
