"""The conformance test every Hand backend must pass (vfopt.backends.check_hand).

Add a backend here (a factory building it unopened) and it is checked like the others.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from vfopt.backends import Command, FingerCommand, Hand, Observation, check_hand
from vfopt.hardware import available as hardware_available
from vfopt.model.state import Friction
from vfopt.problem import Problem, load_problem, load_problems
from vfopt.sim import CameraSettings, Faults, SimHand
from vfopt.vision import available as vision_available

FIG5 = load_problem("problems/fig5.toml")

BACKENDS: dict[str, Callable[[], Hand]] = {
    "sim-ideal": lambda: SimHand(FIG5, Faults.none()),
    "sim-default-faults": lambda: SimHand(FIG5, Faults()),
    "sim-task3-model-error": lambda: SimHand(load_problem_case("problems/table2_task3.toml", 0), Faults()),
    "sim-hardware-faults": lambda: SimHand(FIG5, Faults.hardware()),
}
if vision_available() is None:
    BACKENDS["sim-camera"] = lambda: SimHand(FIG5, Faults(), CameraSettings())
    BACKENDS["sim-camera-hardware-faults"] = lambda: SimHand(FIG5, Faults.hardware(), CameraSettings())
if hardware_available() is None:  # the hardware drivers over emulated devices on pseudo-terminals
    from vfopt.hardware.emulator.rig import make_emulated_hand

    BACKENDS["emulated"] = lambda: make_emulated_hand(FIG5, Faults(), seed=4)
    if vision_available() is None:
        BACKENDS["emulated-camera"] = lambda: make_emulated_hand(FIG5, Faults(), CameraSettings(), seed=4)


def load_problem_case(path: str, case: int) -> Problem:
    return load_problems(path)[case]


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_backend_conforms(name: str) -> None:
    assert check_hand(BACKENDS[name], seed=4) == []


class _Broken:
    """A backend that forgets the rules: it never raises and reports low friction at reset."""

    name = "broken"
    deterministic = False

    def open(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> _Broken:
        return self

    def __exit__(self, *exc: object) -> None: ...

    def reset(self, seed: int | None = None) -> Observation:
        return Observation(0.0, 1.5, 1.6, Friction.LOW, Friction.HIGH)

    def step(self, command: Command, duration_s: float) -> Observation:
        return Observation(0.0, 1.5, 1.6, Friction.LOW, Friction.HIGH)


def test_the_checker_reports_what_a_broken_backend_gets_wrong() -> None:
    failures = check_hand(_Broken)
    text = "\n".join(failures)
    assert "step before open/reset did not raise" in text
    assert "expected both surfaces high" in text
    assert "did not raise ConfigError" in text
    assert "expected the clock to advance" in text


class _OpensOnce(SimHand):
    """The simulator, but a second open fails (as a port opened twice might)."""

    def open(self) -> None:
        if self._open:
            raise RuntimeError("the port is busy")
        super().open()


def test_the_checker_requires_a_second_open_to_do_nothing() -> None:
    failures = check_hand(lambda: _OpensOnce(FIG5, Faults.none()))
    assert failures == ["a second open raised RuntimeError: the port is busy"]


HH = (Friction.HIGH, Friction.HIGH)
HL = (Friction.HIGH, Friction.LOW)
LH = (Friction.LOW, Friction.HIGH)


class _OneWay:
    """A simulated hand that forgets the friction rule in one direction: it takes a direct
    ``before`` -> ``after`` swap of the held finger (quietly passing through {high, high})
    instead of refusing it. Everything else is the simulator's."""

    def __init__(self, before: tuple[Friction, Friction], after: tuple[Friction, Friction]) -> None:
        self._hand = SimHand(FIG5, Faults.none())
        self._swap = (before, after)
        self._commanded = HH
        self.name = "one-way"
        self.deterministic = True

    def open(self) -> None:
        self._hand.open()

    def close(self) -> None:
        self._hand.close()

    def __enter__(self) -> _OneWay:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, seed: int | None = None) -> Observation:
        self._commanded = HH
        return self._hand.reset(seed)

    def step(self, command: Command, duration_s: float) -> Observation:
        if (self._commanded, command.friction) == self._swap:
            self._hand.step(Command(), duration_s)
        obs = self._hand.step(command, duration_s)
        self._commanded = command.friction
        return obs


@pytest.mark.parametrize(("before", "after"), [(HL, LH), (LH, HL)], ids=["hl-to-lh", "lh-to-hl"])
def test_the_checker_reports_a_backend_that_refuses_the_swap_one_way_only(before, after) -> None:  # type: ignore[no-untyped-def]
    failures = check_hand(lambda: _OneWay(before, after), seed=4)
    swap = f"{{{before[0].value}, {before[1].value}}} -> {{{after[0].value}, {after[1].value}}}"
    assert failures == [f"a direct {swap} change did not raise ConfigError"]


def test_finger_commands_check_their_values() -> None:
    with pytest.raises(ValueError, match="finite target"):
        FingerCommand(FingerCommand.position(1.0).drive)
    with pytest.raises(ValueError, match="current"):
        FingerCommand.squeeze(-1.0)
