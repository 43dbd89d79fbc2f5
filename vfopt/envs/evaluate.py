"""Episodes of any policy on the environment, and the paper's measures over them.

:func:`run_episode` plays one episode with a policy (a function of the observation, a
:class:`~vfopt.envs.policies.ControllerPolicy`, or a trained agent's ``predict``) and
returns an :class:`Episode`: how it ended and the paper's four metrics. :func:`summarize`
gives reach rate, accuracy, switches and time over episodes, as experiments/learn.py
reports them.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium

from vfopt.envs.hand_env import VFHandEnv
from vfopt.envs.policies import ControllerPolicy
from vfopt.execution import RunMetrics

Act = Callable[[dict[str, Any]], Any]
"""A policy: observation -> action (None ends the episode, as a finished controller does)."""


@dataclass(frozen=True, slots=True)
class Episode:
    """One episode: ``status`` is reached, fault, truncated or not_reached (the policy
    stopped outside the tolerances); ``message`` says why it ended."""

    problem: str
    status: str
    message: str
    steps: int
    reward: float
    metrics: RunMetrics

    @property
    def reached(self) -> bool:
        return self.status == "reached"


def run_episode(env: gymnasium.Env[Any, Any], policy: Act | ControllerPolicy, *, seed: int,
                case: int | None = None) -> Episode:
    """Play one episode (``reset(seed=seed, options={"case": case})``) of a :class:`VFHandEnv` to its end."""
    raw = env.unwrapped
    assert isinstance(raw, VFHandEnv), f"expected a VFHandEnv, found {type(raw).__name__}"
    options = None if case is None else {"case": case}
    obs, info = env.reset(seed=seed, options=options)
    problem = str(info["problem"])
    if isinstance(policy, ControllerPolicy):
        policy.reset(env)
    steps, total = 0, 0.0
    while True:
        action = policy.act(env) if isinstance(policy, ControllerPolicy) else policy(obs)
        if action is None:  # the policy has finished: judged where the object is, as vfopt.execution.run judges
            why = policy.finished if isinstance(policy, ControllerPolicy) else "the policy stopped"
            status = "reached" if raw.within_tolerance() else "not_reached"
            return Episode(problem, status, why or "", steps, total, raw.metrics())
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total += float(reward)
        if terminated or truncated:
            return Episode(problem, str(info["status"]), str(info["message"]), steps, total, raw.metrics())


@dataclass(frozen=True, slots=True)
class Summary:
    """Over episodes: reached / all, and means over the reached ones (NaN if none)."""

    episodes: int
    reached: int
    error_cm: float
    switches: float
    time_s: float
    path_cm: float
    steps: float

    @property
    def reach_rate(self) -> float:
        return self.reached / self.episodes if self.episodes else math.nan


def summarize(episodes: Sequence[Episode]) -> Summary:
    good = [e for e in episodes if e.reached]

    def mean(values: list[float]) -> float:
        return statistics.fmean(values) if values else math.nan

    return Summary(
        len(episodes), len(good),
        mean([e.metrics.position_error_m * 100 for e in good]),
        mean([float(e.metrics.switches) for e in good]),
        mean([e.metrics.time_s for e in good]),
        mean([e.metrics.path_length_m * 100 for e in good]),
        mean([float(e.steps) for e in good]),
    )
