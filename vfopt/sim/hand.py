"""The simulated hand: a :class:`~vfopt.backends.Hand` backend over the plant and the camera.

``SimHand(problem)`` puts the TRUE object (``problem.true_model``) at ``problem.start``;
controllers get the believed ``problem.model``. Every random process (slip, move errors,
noise, switch delays, dropped frames, image noise, the encoders' and the camera's
calibration, occlusion events) draws from generators made from the seed given to
:meth:`SimHand.reset`, so a seed fixes the whole episode.
"""

from __future__ import annotations

import math
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from vfopt.backends import Command, Finger, HandStateError, Observation
from vfopt.errors import ConfigError
from vfopt.model import KinematicModel
from vfopt.model.state import FingerState, ObjectPose
from vfopt.sim.camera import CameraSettings, SimCamera, Snapshot
from vfopt.sim.faults import Faults
from vfopt.sim.plant import Plant, PlantState

if TYPE_CHECKING:
    from vfopt.problem import Problem
    from vfopt.vision.camera import Camera
    from vfopt.vision.markers import MarkerLayout

MAX_SUBSTEP_S = 1.0 / 30.0
"""Longest integration step of the plant; a longer ``step`` is split into equal substeps."""
ENCODER_STREAM = 4
"""The encoder calibration of a run is drawn from a generator seeded with (seed, ENCODER_STREAM)."""


class SimHand:
    """The simulator backend.

    Parameters
    ----------
    problem
        The plant uses ``problem.true_model``, ``problem.start`` and ``problem.limits``.
    faults
        :class:`Faults`; the default is the default fault set (slip on).
    camera
        :class:`CameraSettings` for rendered frames, or None for a hand without a camera
        (observations never carry a frame).
    vision_camera, layout
        The pinhole camera and the marker layout the frames are rendered with (defaults
        of :mod:`vfopt.vision`).
    start
        Override the start state (a finger state of the true model).
    """

    deterministic = True

    def __init__(
        self,
        problem: Problem,
        faults: Faults | None = None,
        camera: CameraSettings | None = None,
        *,
        vision_camera: Camera | None = None,
        layout: MarkerLayout | None = None,
        start: FingerState | None = None,
    ) -> None:
        self.name = "sim"
        self.model: KinematicModel = problem.true_model
        self.plant = Plant(problem.true_model, problem.limits, Faults() if faults is None else faults)
        self.start = problem.start if start is None else start
        self.camera_settings = camera
        self._vision_camera = vision_camera
        self._layout = layout
        self._camera: SimCamera | None = None
        self._state: PlantState | None = None
        self._rng = np.random.default_rng(0)
        self._seed = 0
        self._open = False

    # -- context ---------------------------------------------------------------------
    def open(self) -> None:
        if self.camera_settings is not None and self._camera is None:
            from vfopt.vision import available

            why_not = available()
            if why_not is not None:
                raise ConfigError(f"the simulated camera renders with OpenCV, which is not usable: {why_not}",
                                  key="camera")
            self._camera = SimCamera(self.model, self.camera_settings, self._vision_camera, self._layout,
                                     faults=self.plant.faults)
        self._open = True

    def close(self) -> None:
        self._open = False
        self._state = None

    def __enter__(self) -> SimHand:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- episode ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        if not self._open:
            raise HandStateError("the simulated hand is not open: use it as a context manager or call open()")
        self._seed = 0 if seed is None else int(seed)
        if self._seed < 0:
            raise ConfigError(f"expected a seed >= 0, found {seed!r}", key="seed")
        self._rng = np.random.default_rng(self._seed)
        self._state = self.plant.calibrate(
            self.plant.initial(self.start), np.random.default_rng((self._seed, ENCODER_STREAM))
        )
        if self._camera is not None:
            self._camera.reset(self._seed)
            self._record(self._state)
        return self._observe(self._state, capture=True)

    def step(self, command: Command, duration_s: float) -> Observation:
        if not self._open or self._state is None:
            raise HandStateError("the simulated hand is not open and reset: call reset() first")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ConfigError(f"expected a step duration > 0 s, found {duration_s!r}", key="duration_s")
        n = max(1, math.ceil(duration_s / MAX_SUBSTEP_S - 1e-9))
        dt = duration_s / n
        state = self._state
        for _ in range(n):
            state = self.plant.step(state, command, dt, self._rng)
            if self._camera is not None:
                self._record(state)
        self._state = state
        return self._observe(state, capture=command.capture)

    # -- ground truth ----------------------------------------------------------------
    def true_pose(self) -> ObjectPose:
        if self._state is None:
            raise HandStateError("the simulated hand is not reset")
        return self._state.pose

    def true_state(self) -> PlantState:
        """The plant's whole state (simulator only: what a real hand cannot tell)."""
        if self._state is None:
            raise HandStateError("the simulated hand is not reset")
        return self._state

    def true_camera(self) -> Camera | None:
        """The camera the frames are rendered with this run (calibration errors included), or None."""
        return None if self._camera is None else self._camera.true_camera

    @property
    def frames_rendered(self) -> int:
        return 0 if self._camera is None else self._camera.rendered

    # -- internals -------------------------------------------------------------------
    def _record(self, state: PlantState) -> None:
        assert self._camera is not None
        self._camera.record(Snapshot(state.t_s, state.left.theta_rad, state.right.theta_rad, state.pose))

    def _observe(self, state: PlantState, capture: bool) -> Observation:
        faults = self.plant.faults
        noise = faults.encoder_noise_rad
        left = state.left.theta_rad + state.encoder_offset(Finger.LEFT)  # Python floats: numpy's float64 values,
        right = state.right.theta_rad + state.encoder_offset(Finger.RIGHT)  # without a 2-array's overhead
        if noise > 0:
            e_left, e_right = self._rng.standard_normal(2)
            left, right = left + noise * float(e_left), right + noise * float(e_right)
        quantum = faults.quantum_rad
        if quantum > 0:
            left, right = _quantized(left, quantum), _quantized(right, quantum)
        frame, frame_t = (None, None)
        if capture and self._camera is not None:
            frame, frame_t = self._camera.frame(state.t_s)
        return Observation(
            t_s=state.t_s,
            theta_left_rad=left,
            theta_right_rad=right,
            friction_left=state.reported[0],
            friction_right=state.reported[1],
            moving_left=state.left.moving,
            moving_right=state.right.moving,
            frame=frame,
            frame_t_s=frame_t,
            fault=state.fault,
            message=state.message,
        )


def _quantized(x: float, quantum: float) -> float:
    """``np.round(x / quantum) * quantum`` (half to even), to the bit: a zero keeps the sign of x / quantum."""
    steps = x / quantum
    k = round(steps)
    return (k if k else math.copysign(0.0, steps)) * quantum
