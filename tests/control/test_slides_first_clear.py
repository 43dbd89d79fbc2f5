""":func:`vfopt.control.slides.first_creep_clear` finds the index the whole slip budget would.

The servo asks for the first candidate slide (the whole way, then shorter ones) whose slip
budget holds; checking the first candidate alone before the rest must give the same index as
:func:`creep_clear` over every slide, or closed-loop runs would change.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfopt.control import slides
from vfopt.control.slides import chains_at, creep_clear, first_creep_clear, sliding_d
from vfopt.model import FingerState, KinematicModel, Mode
from vfopt.model.geometry import Rectangle

MODELS = (KinematicModel(), KinematicModel(obj=Rectangle(0.020, 0.020)))


def _reference(model: KinematicModel, state: FingerState, mode: Mode, d: np.ndarray, candidates: np.ndarray,
               creep: float, budget: float, encoder: tuple[float, float] | None,
               seat: slides.ChainAt | None) -> int | None:
    ok = np.zeros(len(d), dtype=bool)
    ok[candidates] = True
    hits = np.flatnonzero(ok & creep_clear(model, state, mode, d, creep, budget, encoder, seat))
    return int(hits[0]) if len(hits) else None


@pytest.mark.parametrize("model", MODELS, ids=("cube", "small"))
def test_the_first_clear_candidate_is_the_whole_budgets(model: KinematicModel) -> None:
    rng = np.random.default_rng(5)
    found, firsts, refusals = 0, 0, 0
    for trial in range(150):
        mode = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        state = FingerState(float(rng.uniform(0.06, 0.13)), float(rng.uniform(0.06, 0.13)), int(rng.integers(0, 4)))
        chains = chains_at(model, state, mode)
        seat = chains.get(mode)
        if seat is None:
            continue
        d0 = sliding_d(state, mode)
        n = int(rng.integers(1, 21))
        shape = trial % 3
        if shape == 0:  # the servo's slide_to: the whole way, then fractions of it
            d = d0 + float(rng.uniform(-0.05, 0.05)) * np.linspace(1.0, 0.05, n)
        elif shape == 1:  # select_slide: a step and its halvings, one of them not moving
            d = d0 + float(rng.uniform(-0.02, 0.02)) / 2.0 ** np.arange(n)
            d[-1] = d0
        else:  # both ways: the whole budget at once
            d = d0 + rng.uniform(-0.03, 0.03, n)
        candidates = np.flatnonzero(rng.random(n) < 0.7)
        creep, budget = float(rng.uniform(-0.3, 0.5)), float(rng.uniform(0.0, 0.4))
        encoder = None if trial % 5 == 0 else (seat.theta_left_rad + float(rng.normal(0, 0.02)),
                                               seat.theta_right_rad + float(rng.normal(0, 0.02)))
        want = _reference(model, state, mode, d, candidates, creep, budget, encoder, seat)
        got = first_creep_clear(model, state, mode, d, candidates, creep, budget, encoder, seat)
        assert got == want, (trial, got, want)
        found += want is not None
        refusals += want is None
        firsts += want is not None and len(candidates) > 0 and want == int(candidates[0])
    assert found and refusals and firsts < found  # first candidates passed, later ones, and none at all


def test_it_can_be_switched_to_the_whole_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    model, state = MODELS[0], FingerState(0.10, 0.10, 0)
    seat = chains_at(model, state, Mode.SLIDE_RIGHT)[Mode.SLIDE_RIGHT]
    d = np.array([0.126, 0.115, 0.105])
    calls: list[int] = []
    real = slides.creep_clear

    def counting(*args: object, **kwargs: object) -> np.ndarray:
        calls.append(len(args[3]))  # type: ignore[arg-type]
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(slides, "creep_clear", counting)
    assert first_creep_clear(model, state, Mode.SLIDE_RIGHT, d, np.arange(3), 0.0, 0.3, None, seat) == 1
    assert calls == [1, 2]  # the whole way alone (refused by the budget), then the rest
    calls.clear()
    monkeypatch.setattr(slides, "LAZY_BUDGET", False)
    assert first_creep_clear(model, state, Mode.SLIDE_RIGHT, d, np.arange(3), 0.0, 0.3, None, seat) == 1
    assert calls == [3]
