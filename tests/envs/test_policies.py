"""IBVS and hybrid as policies over the environment's actions, and the episode runner."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("gymnasium")

from vfopt.control.ibvs import IbvsParams
from vfopt.envs.evaluate import run_episode, summarize
from vfopt.envs.hand_env import VFHandEnv
from vfopt.envs.policies import ControllerPolicy

FIG5 = str(Path(__file__).resolve().parents[2] / "problems" / "fig5.toml")


@pytest.mark.parametrize(("kind", "max_switches"), [("ibvs", 16), ("hybrid", 8)])
def test_the_controllers_reach_fig5_choosing_among_the_envs_actions(kind: str, max_switches: int) -> None:
    env = VFHandEnv(FIG5, perception="mocap", max_steps=60)
    chosen: list[str] = []
    step = env.step

    def recording_step(action: int) -> Any:
        assert env.action_space.contains(action)
        chosen.append(env.actions[action].label)
        return step(action)

    env.step = recording_step  # type: ignore[method-assign]
    episode = run_episode(env, ControllerPolicy(kind), seed=3)
    assert episode.status == "reached", episode.message
    assert episode.metrics.position_error_m <= 0.001 and episode.metrics.switches <= max_switches
    assert len(chosen) == episode.steps < 40 and episode.reward > 10.0  # the bonus and the progress, less the costs
    assert any("slide" in label for label in chosen)


@pytest.mark.parametrize("kind", ["ibvs", "hybrid"])
def test_the_controllers_wait_for_the_frame_at_the_end_of_a_long_action(kind: str) -> None:
    """docs/gym.md's random problems (seed 77, mocap): a step runs its action to the end without a frame,
    and the replayed controller waited for one; with its 2 s frame timeout, 5 of these first 6 episodes
    of IBVS ended lost_marker ("no camera frame for 2 s") before any progress."""
    from vfopt.envs.problems import RandomProblems

    env = VFHandEnv(RandomProblems(count=30, seed=77), perception="mocap")
    episodes = []
    for i in range(6):
        policy = ControllerPolicy(kind)
        episodes.append(run_episode(env, policy, seed=i, case=i + 1))
        assert "lost_marker" not in str(policy.finished), (i, policy.finished)
    assert summarize(episodes).reached >= 5


def test_a_controller_that_gives_up_ends_the_episode_where_the_object_is() -> None:
    env = VFHandEnv(FIG5, perception="mocap")
    policy = ControllerPolicy("ibvs", controller_options={"ibvs": IbvsParams(max_iterations=2)})
    episode = run_episode(env, policy, seed=0)
    assert episode.status == "not_reached" and "iteration cap of 2" in episode.message
    assert policy.act(env) is None and 2 <= episode.steps <= 6
    summary = summarize([episode])
    assert summary.episodes == 1 and summary.reached == 0 and summary.reach_rate == 0.0


def test_a_policy_over_a_continuous_env_or_without_feedback_is_refused() -> None:
    with pytest.raises(ValueError, match="feedforward chooses no actions"):
        ControllerPolicy("feedforward")
    with pytest.raises(ValueError, match="expected ibvs or hybrid, found 'pid'"):
        ControllerPolicy("pid")
    continuous = VFHandEnv(FIG5, perception="mocap", continuous=True)
    continuous.reset(seed=0)
    with pytest.raises(ValueError, match="expected a discrete VFHandEnv"):
        ControllerPolicy("ibvs").reset(continuous)
