"""Which problem an episode solves: one from a file, a case of a set, or seeded random ones.

``problems`` (the environment's argument) is one of

- a problem file: every episode is that problem;
- a problem-set file (``[set]`` in ``problems/*.toml``) with ``case`` N: every episode is
  case N (1-based); without ``case``, each episode draws a case from the environment's
  generator;
- :class:`RandomProblems`: ``count`` random feasible start/goal pairs drawn with
  :func:`vfopt.problem_sets.random_feasible_pairs` from ``seed`` (what a set file's
  ``[set]`` section makes, without the file), each episode drawing one;
- a :class:`~vfopt.problem.Problem`, or a sequence of them.

``reset(options={"case": N})`` picks case N of whatever the source holds. Files are read,
and random pairs drawn, at the first ``reset`` (no I/O when the environment is made).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np

from vfopt.errors import ConfigError
from vfopt.problem import Problem

DEFAULT_RANDOM_COUNT = 100


@dataclass(frozen=True, slots=True)
class RandomProblems:
    """``count`` random feasible problems drawn from ``seed`` (see :func:`vfopt.problem_sets.random_feasible_pairs`).

    ``orientation``: ``"different"`` (position and orientation, Table II tasks 2-3) or
    ``"same"`` (position only, task 1). Drawing takes about 15 ms a problem.
    """

    count: int = DEFAULT_RANDOM_COUNT
    seed: int = 0
    orientation: str = "different"

    def __post_init__(self) -> None:
        from vfopt.problem_sets import Orientation

        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise ConfigError(f"expected an integer count >= 1, found {self.count!r}", key="problems.count")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"expected an integer seed >= 0, found {self.seed!r}", key="problems.seed")
        Orientation.parse(self.orientation)

    def problems(self) -> list[Problem]:
        from vfopt.problem import problems_from_dict

        data = {"name": f"random{self.count}-seed{self.seed}",
                "set": {"generator": "random_feasible", "count": self.count, "seed": self.seed,
                        "orientation": self.orientation}}
        return problems_from_dict(data, source="<RandomProblems>")


ProblemSpec = Union[str, "os.PathLike[str]", Problem, Sequence[Problem], RandomProblems]


@dataclass(slots=True)
class ProblemSource:
    """The problems of a :data:`ProblemSpec`, loaded on first use, and the episode's choice."""

    spec: ProblemSpec
    case: int | None = None
    _problems: list[Problem] | None = None

    def __post_init__(self) -> None:
        spec = self.spec
        if not isinstance(spec, (str, os.PathLike, Problem, RandomProblems)) and not (
            isinstance(spec, Sequence) and spec and all(isinstance(p, Problem) for p in spec)
        ):
            raise ConfigError(
                f"expected a problem file, a Problem, a sequence of Problems or RandomProblems, found {spec!r}",
                key="problems",
            )
        if self.case is not None and (isinstance(self.case, bool) or not isinstance(self.case, int)
                                      or self.case < 1):
            raise ConfigError(f"expected a case >= 1 (1-based) or None, found {self.case!r}", key="case")

    def problems(self) -> list[Problem]:
        if self._problems is None:
            spec = self.spec
            if isinstance(spec, Problem):
                found = [spec]
            elif isinstance(spec, RandomProblems):
                found = spec.problems()
            elif isinstance(spec, (str, os.PathLike)):
                from vfopt.problem import load_problems

                found = load_problems(spec)
            else:
                found = list(spec)
            if self.case is not None:
                found = [_case(found, self.case, self._name())]
            self._problems = found
        return self._problems

    def choose(self, rng: np.random.Generator, case: int | None = None) -> Problem:
        """Case ``case`` (1-based) if given, the only problem if there is one, else one drawn with ``rng``."""
        problems = self.problems()
        if case is not None:
            return _case(problems, case, self._name())
        if len(problems) == 1:
            return problems[0]
        return problems[int(rng.integers(len(problems)))]

    def _name(self) -> str:
        return os.fspath(self.spec) if isinstance(self.spec, (str, os.PathLike)) else "problems"


def _case(problems: list[Problem], case: object, where: str) -> Problem:
    if isinstance(case, bool) or not isinstance(case, (int, np.integer)) or not 1 <= case <= len(problems):
        raise ConfigError(f"expected a case from 1 to {len(problems)}, found {case!r}", source=where, key="case")
    return problems[int(case) - 1]
