"""Hand backends by name: the package's (sim, emulated, hardware) and the plugins' (entry
points ``vfopt.backends``, docs/extending.md).

A backend is made from what ``vfopt run`` knows before it plans, a :class:`BackendInputs`
(the problem, the seed, the faults the user chose, the backend's options), by its spec's
``factory``; the result is an unopened :class:`~vfopt.backends.Hand`. ``vfopt run`` then
opens it (so a missing device fails before planning), and the run loop uses it as a
context manager (a second ``open`` must do nothing) and closes it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vfopt.errors import CommunicationError, ConfigError
from vfopt.plugins import Catalog, Group

if TYPE_CHECKING:
    from vfopt.backends import Hand
    from vfopt.hardware.config import HandConfig
    from vfopt.problem import Problem
    from vfopt.sim import Faults
    from vfopt.vision.camera import Camera

log = logging.getLogger(__name__)

@dataclass(frozen=True, slots=True)
class BackendInputs:
    """What a backend is made from: what ``vfopt run`` knows before it plans.

    Parameters
    ----------
    problem
        The problem (a simulated plant starts at its start, on its true model).
    seed
        The run's seed (``--seed``); the run loop also passes it to ``reset``.
    faults
        The name of the fault set the user chose (``--faults``: a :class:`vfopt.sim.faults.FaultPreset`).
    options
        The backend's options (``--backend-option KEY=VALUE``, and ``--hardware`` /
        ``--camera`` as ``hardware`` / ``camera``), as text; only keys the spec declares.
    fault_set
        The simulator's fault set that ``faults`` names, as ``vfopt run`` resolved it (with
        any ``--fault NAME=VALUE`` overrides; None: :meth:`simulated_faults` resolves the
        name), for backends built on :mod:`vfopt.sim`.
    """

    problem: Problem
    seed: int = 0
    faults: str = "default"
    options: Mapping[str, str] = field(default_factory=dict)
    fault_set: Faults | None = None

    def simulated_faults(self) -> Faults:
        """:attr:`fault_set`, or the fault set :attr:`faults` names."""
        if self.fault_set is not None:
            return self.fault_set
        from vfopt.sim.faults import fault_preset

        return fault_preset(self.faults)


@dataclass(frozen=True, slots=True)
class BackendSpec:
    """A hand backend the registry can make.

    Parameters
    ----------
    name
        Its ``--backend`` name.
    summary
        One line for ``vfopt run --help``.
    factory
        ``factory(inputs: BackendInputs) -> Hand``: a fresh, unopened hand. Raise
        :class:`~vfopt.errors.ConfigError` for a bad option.
    options
        The options it takes, name -> what it is (for the help and to refuse others).
    detector_camera
        ``detector_camera(inputs) -> Camera | None``: the calibrated camera its frames come
        from, for the marker detector, called once the hand is open; None (the default):
        the detector's default intrinsics (those the simulator renders with).
    """

    name: str
    summary: str
    factory: Callable[[BackendInputs], Hand]
    options: Mapping[str, str] = field(default_factory=dict)
    detector_camera: Callable[[BackendInputs], Camera | None] | None = None


def open_or_explain(hand: Hand) -> None:
    """Open ``hand``; a device that is not there is bad input (exit 2): one line naming the port."""
    try:
        hand.open()
    except CommunicationError as exc:
        raise ConfigError(f"{exc} (is the hand connected and powered, and is this its port?)") from None


# ---------------------------------------------------------------------------------------
# The package's backends
# ---------------------------------------------------------------------------------------

HARDWARE_OPTION = {"hardware": "the hand's configuration file (TOML; default hardware/vf_hand.toml)"}
CAMERA_OPTION = {"camera": "the camera calibration file (default: the configuration's camera.calibration_file)"}


def _sim(inputs: BackendInputs) -> Hand:
    from vfopt.sim import CameraSettings, SimHand

    return SimHand(inputs.problem, inputs.simulated_faults(), CameraSettings())


def load_config(path: str | None, *, required: bool) -> HandConfig | None:
    """The hand configuration of ``path`` (the default file if None and ``required``).

    None when not ``required`` and no ``path``.
    """
    from vfopt.hardware.config import DEFAULT_CONFIG_PATH, load_hand_config

    if path is None and not required:
        return None
    return load_hand_config(DEFAULT_CONFIG_PATH if path is None else path)


def _config(inputs: BackendInputs, *, required: bool) -> HandConfig | None:
    return load_config(inputs.options.get("hardware"), required=required)


def _emulated(inputs: BackendInputs) -> Hand:
    from vfopt.hardware.emulator.rig import make_emulated_hand
    from vfopt.sim import CameraSettings

    return make_emulated_hand(inputs.problem, inputs.simulated_faults(), CameraSettings(),
                              config=_config(inputs, required=False), seed=inputs.seed)


def _hardware(inputs: BackendInputs) -> Hand:
    from vfopt.hardware.camera import CaptureCamera
    from vfopt.hardware.clock import MonotonicClock
    from vfopt.hardware.hand import HardwareHand

    config = _config(inputs, required=True)
    assert config is not None
    clock = MonotonicClock()
    return HardwareHand(config, camera=CaptureCamera(config.camera_index, clock=clock), clock=clock)


def _hardware_camera(inputs: BackendInputs) -> Camera | None:
    from vfopt.hardware.camera_calibration import load_camera_calibration

    config = _config(inputs, required=True)
    assert config is not None
    path = inputs.options.get("camera", config.camera_file)
    if path is None:
        log.warning("no camera calibration (--camera FILE or camera.calibration_file): the marker detector "
                    "assumes the default intrinsics of vfopt.vision.Camera")
        return None
    return load_camera_calibration(path).camera()


def builtin_specs() -> list[BackendSpec]:
    return [
        BackendSpec("sim", "the simulator: model error, slip and a rendered camera (the default)", _sim),
        BackendSpec("emulated", "the hardware drivers over emulated devices driven by the simulator", _emulated,
                    HARDWARE_OPTION),
        BackendSpec("hardware", "the real hand of --hardware (Dynamixel motors, friction servos, a USB camera)",
                    _hardware, {**HARDWARE_OPTION, **CAMERA_OPTION}, _hardware_camera),
    ]


BACKENDS: Catalog[BackendSpec] = Catalog("backend", BackendSpec, builtin_specs(), Group.BACKENDS)
"""The backends of ``vfopt run --backend``: the built-ins, then the plugins'."""
