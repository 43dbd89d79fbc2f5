""":func:`vfopt.control.slides.first_creep_clear` finds the index the whole slip budget would.

The servo asks for the first candidate slide (the whole way, then shorter ones) whose slip
budget holds; checking the first candidate alone before the rest must give the same index as
:func:`creep_clear` over every slide, or closed-loop runs would change.
"""

from __future__ import annotations

import numpy as np
import pytest
from slide_fields import choice_fields

from vfopt.control import slides
from vfopt.control.slides import chains_at, creep_clear, first_creep_clear, sliding_d
from vfopt.model import FingerState, KinematicModel, Mode, kinematics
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


@pytest.mark.parametrize("model", MODELS, ids=("cube", "small"))
def test_the_best_residual_first_picks_the_slide_every_chains_sizing_would(model: KinematicModel,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """select_slide sizes the chains best residual first and stops at the first that fits (LAZY_MODES): the
    same choice, to the last bit, as sizing both and taking the best, where the best fits and where it does
    not (near the travel's ends and the joint limits, with a slip budget, with contacts beyond the travel)."""
    rng = np.random.default_rng(9)
    picked: dict[str, int] = {"best": 0, "second": 0, "none": 0}
    sizings: list[int] = []
    real = kinematics.feasible  # called once a sizing (the slip budget does not)

    def counting(*args: object, **kwargs: object) -> object:
        sizings.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    for trial in range(400):
        seat = (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)[trial % 2]
        state = FingerState(float(rng.uniform(0.06, 0.135)), float(rng.uniform(0.06, 0.135)), int(rng.integers(4)))
        creep, budget = (0.0, 0.0) if trial % 3 == 0 else (float(rng.uniform(0.0, 0.4)), float(rng.uniform(0.0, 0.3)))
        encoder = None if trial % 4 == 0 else (float(rng.uniform(0.3, 2.8)), float(rng.uniform(0.3, 2.8)))
        chains = chains_at(model, state, seat, encoder, creep=creep, landing_m=float(rng.uniform(0.0, 0.002)))
        if not chains:
            continue
        v_ref = {mode: rng.normal(0.0, 0.004, 2) for mode in (Mode.SLIDE_RIGHT, Mode.SLIDE_LEFT)}
        contacts = None if trial % 5 else FingerState(state.d_left_m + 0.001, state.d_right_m, state.quarter_turns)
        kwargs = dict(switch_penalty=float(rng.choice([0.0, 0.2, 5.0])), chains=chains, encoder=encoder,
                      rule=("decompose", "paper")[trial % 7 == 0], creep=creep, creep_budget=budget,
                      contacts=contacts, max_step_m=float(rng.choice([0.005, 0.02, 0.06])))
        sizings.clear()
        with monkeypatch.context() as m:
            m.setattr(kinematics, "feasible", counting)
            got = slides.select_slide(model, state, seat, v_ref, **kwargs)  # type: ignore[arg-type]
        with monkeypatch.context() as m:
            m.setattr(slides, "LAZY_MODES", False)
            want = slides.select_slide(model, state, seat, v_ref, **kwargs)  # type: ignore[arg-type]
        assert choice_fields(got) == choice_fields(want), trial
        picked["none" if want is None else "best" if len(sizings) == 1 else "second"] += 1
    # the best chain's slide taken, the other's where the best could not be sized, and neither
    assert min(picked.values()) > 5, picked
