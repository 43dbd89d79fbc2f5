"""``traced-sim``: vfopt's simulator, writing every command and observation to a file.

A backend is a :class:`vfopt.Hand` (``open``/``close``, a context manager, ``reset(seed)``,
``step(command, duration_s)``) made by a factory from a :class:`vfopt.BackendInputs`:
what ``vfopt run`` knows before it plans (the problem, the seed, the fault set's name,
the backend's options). This one wraps the simulator and forwards the optional
capabilities the run loop looks for (``true_pose``: where the object really is;
``counters``: what it counted, reported in the run's stats).

Each line of the trace is one JSON object: ``{"t_s", "command": {...}, "observation": {...}}``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from vfopt import BackendInputs, BackendSpec, ConfigError, Hand
from vfopt.backends import Command, Observation
from vfopt.model.state import ObjectPose
from vfopt.sim import CameraSettings, SimHand


class TracedHand:
    """A :class:`vfopt.Hand` that runs ``inner`` and appends each step to ``trace_path``.

    The file is opened in :meth:`open` (no I/O in the constructor) and closed in :meth:`close`.
    """

    def __init__(self, inner: SimHand, trace_path: Path) -> None:
        self.inner = inner
        self.trace_path = trace_path
        self.name = "traced-sim"
        self.deterministic = inner.deterministic
        self._file: IO[str] | None = None
        self._steps = 0

    def open(self) -> None:
        if self._file is not None:
            return  # vfopt run opens a backend before planning, and the run loop again
        self.inner.open()
        self._file = self.trace_path.open("w", encoding="utf-8")

    def close(self) -> None:
        self.inner.close()
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> TracedHand:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def reset(self, seed: int | None = None) -> Observation:
        obs = self.inner.reset(seed)
        self._write({"t_s": obs.t_s, "reset": seed, "observation": _observation(obs)})
        return obs

    def step(self, command: Command, duration_s: float) -> Observation:
        obs = self.inner.step(command, duration_s)  # the simulator refuses unsafe commands and closed use
        self._steps += 1
        self._write({"t_s": obs.t_s, "command": _command(command), "observation": _observation(obs)})
        return obs

    def true_pose(self) -> ObjectPose:
        return self.inner.true_pose()

    def counters(self) -> Mapping[str, int]:
        return {"traced_steps": self._steps}

    def _write(self, record: dict[str, Any]) -> None:
        if self._file is not None:
            self._file.write(json.dumps(record) + "\n")


def _command(command: Command) -> dict[str, Any]:
    return {
        "friction": [command.friction_left.value, command.friction_right.value],
        "left": {"drive": command.left.drive.value, "target_rad": _finite(command.left.target_rad)},
        "right": {"drive": command.right.drive.value, "target_rad": _finite(command.right.target_rad)},
    }


def _observation(obs: Observation) -> dict[str, Any]:
    return {
        "theta_left_rad": obs.theta_left_rad,
        "theta_right_rad": obs.theta_right_rad,
        "friction": [obs.friction_left.value, obs.friction_right.value],
        "frame": obs.frame is not None,
        "fault": None if obs.fault is None else obs.fault.value,
    }


def _finite(value: float) -> float | None:
    return value if value == value else None  # NaN (no target) as null


def make_traced_sim(inputs: BackendInputs) -> Hand:
    """The factory: the simulator of ``inputs.problem`` with the fault set the user chose, traced."""
    trace = inputs.options.get("trace")
    if not trace:
        raise ConfigError("expected --backend-option trace=FILE (where to write the trace)", key="trace")
    return TracedHand(SimHand(inputs.problem, inputs.simulated_faults(), CameraSettings()), Path(trace))


def backend_specs() -> list[BackendSpec]:
    return [
        BackendSpec(
            "traced-sim", "the simulator, every command and observation written to a file",
            make_traced_sim, {"trace": "the JSON-lines file to write (required)"},
        )
    ]
