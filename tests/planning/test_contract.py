"""One contract over every registered planner (the OMPL way: one test, all planners).

The checks are the package's (:mod:`vfopt.planning.contract`), the same a plugin author
runs on their planner with :func:`vfopt.check_planner`; installed plugins' planners are
registered, so they are checked here too.
"""

from __future__ import annotations

from collections.abc import Mapping

import pytest

from vfopt.planning.base import Budget, PlanResult, PlanStatus
from vfopt.planning.contract import CONTRACT, check_planner
from vfopt.planning.registry import REGISTRY
from vfopt.problem import Problem

AVAILABLE = [name for name in REGISTRY.names() if REGISTRY.spec(name).available() is None]


@pytest.mark.parametrize("check", [check for _, check in CONTRACT], ids=[name for name, _ in CONTRACT])
@pytest.mark.parametrize("name", AVAILABLE)
def test_contract(name: str, check) -> None:  # type: ignore[no-untyped-def]
    assert check(lambda: REGISTRY.create(name), 0.001) == []


class _Careless:
    """Says it reached every goal, with no plan, and never stops at a budget."""

    name = "careless"

    @property
    def params(self) -> Mapping[str, object]:
        return {}

    def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
        return PlanResult(PlanStatus.EXACT, "done", "someone-else", {})


def test_the_contract_names_what_a_careless_planner_gets_wrong() -> None:
    failures = check_planner(_Careless)
    assert "solves-fig4: expected waypoints with an exact plan, found none" in failures
    assert any(f.startswith("invalid-endpoints: a start below the travel: expected status invalid_start")
               for f in failures)
    assert any(f.startswith("infeasible: ") and "found exact: done" in f for f in failures)
    assert "budget: expected status timeout, found exact: done" in failures
    assert "budget: expected 5 expansions, found 0" in failures
    assert not any(f.startswith("deterministic") for f in failures)


def test_a_planner_that_raises_fails_each_check_and_the_rest_still_run() -> None:
    class Raising(_Careless):
        def solve(self, problem: Problem, budget: Budget | None = None) -> PlanResult:
            raise RuntimeError("boom")

    failures = check_planner(Raising)
    assert failures == [f"{name}: raised RuntimeError: boom" for name, _ in CONTRACT]


def test_a_good_planner_passes_the_whole_contract() -> None:
    assert check_planner(lambda: REGISTRY.create("astar")) == []
