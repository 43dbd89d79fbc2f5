"""What goes wrong on the simulated hand, each fault configurable and seeded.

Three fault sets have names (:class:`FaultPreset`, ``vfopt run --faults NAME``):

- ``default``: :class:`Faults` (), gentle slip and move errors, the set every test and
  Table II have always used;
- ``none``: :meth:`Faults.none`, an ideal hand;
- ``hardware``: :meth:`Faults.hardware`, calibrated so that feedforward execution of a
  plan is as inaccurate as on the paper's hand (docs/execution.md says how).

Every field's range is in :data:`RANGES`; a value outside it is a :class:`ConfigError`.
The plant's faults draw from the hand's generator; the per-run draws (encoder
calibration, camera calibration, occlusion events) from generators seeded with the run's
seed and a stream number of their own, so that adding them does not change the plant's
draws (the ``default`` set's runs are what they always were).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, fields, replace

from vfopt.errors import ConfigError

MOTOR_TICK_RAD = 2.0 * math.pi / 4096.0
"""One Dynamixel position tick (4096 per revolution, REFERENCE.md section 7)."""
GRIP_REFERENCE_D_M = 0.0975
"""Contact distance from the pivot at which the squeeze gives its nominal normal force (mid-travel)."""

_DEG = math.pi / 180.0

RANGES: dict[str, tuple[float, float]] = {
    "slip_bias": (-1.0, 1.0),
    "slip_std": (0.0, 1.0),
    "roll_slip_std_m": (0.0, 0.01),
    "step_scale_std": (0.0, 0.5),
    "position_noise_rad": (0.0, 5.0 * _DEG),
    "encoder_noise_rad": (0.0, 5.0 * _DEG),
    "quantum_rad": (0.0, 5.0 * _DEG),
    "switch_delay_s": (-1.0, 5.0),
    "switch_jitter_s": (0.0, 5.0),
    "grip_min": (0.0, 1.0),
    "grip_std": (0.0, 0.5),
    "grip_lever": (0.0, 1.0),
    "reseat_std_m": (0.0, 0.01),
    "encoder_offset_std_rad": (0.0, 5.0 * _DEG),
    "encoder_drift_std_rad_s": (0.0, 0.1 * _DEG),
    "camera_focal_std": (0.0, 0.2),
    "camera_principal_std_px": (0.0, 50.0),
    "camera_height_std_m": (0.0, 0.05),
    "occlusion_rate_hz": (0.0, 10.0),
    "occlusion_duration_s": (0.0, 10.0),
    "occlusion_share": (0.0, 0.75),
}
"""Inclusive [low, high] of every :class:`Faults` field (a value outside is a ConfigError)."""


@dataclass(frozen=True, slots=True)
class Faults:
    """The simulated hand's imperfections (every default is today's ``default`` set).

    Parameters
    ----------
    slip_bias, slip_std
        Slip: while the object slides, its sticking contact creeps along the sticking
        pad, in the direction of the slide, at each step by slip_bias times the slide's
        length (what the sliding contact really moves, the creep's own share included)
        plus slip_std * N(0, 1) times the length it would slide without slip, times the
        grip's weakness (see ``grip_*``; :meth:`vfopt.sim.plant.Plant._creep`): a slide's
        creep per unit of its length is slip_bias times the weakness, give or take the
        noise.
    roll_slip_std_m
        Each contact coordinate shifts by N(0, std) when a roll completes.
    step_scale_std
        A position move falls short or overshoots: it travels g times the commanded
        distance, g ~ N(1, step_scale_std) drawn per move.
    position_noise_rad
        Where a position move settles: its target plus N(0, std) (actuator noise).
    encoder_noise_rad
        Noise of each encoder reading, N(0, std).
    quantum_rad
        Motor resolution: targets and readings are rounded to it (0: none).
    switch_delay_s, switch_jitter_s
        A friction surface finishes switching switch_delay_s + U(0, switch_jitter_s) after
        the nominal switching time (``MotionLimits.friction_switch_s``), which is when the
        hand reports the new state: a finger moved right after the report still moves
        under the old friction. A negative delay finishes before the report (never before
        the command: the plant clamps). :meth:`switch_range_s` gives the range.
    grip_min
        The weakest grip, as a fraction of the nominal ``SQUEEZE_CURRENT_A`` squeeze, that
        holds the object while the other finger moves; weaker drops it.
    grip_std, grip_lever
        The grip model. The normal force of the grasp is the squeezing finger's torque
        over its contact's distance d from the pivot, and varies from move to move
        (contact, gearbox friction): relative to the nominal,

        .. math:: N / N_0 = g \\, (I / I_0) \\, (d_0 / d)^{\\lambda},
                  \\qquad g \\sim \\mathcal{N}(1, \\sigma_g) \\text{ per move},

        with I the commanded squeeze current, d_0 = :data:`GRIP_REFERENCE_D_M`, lambda
        = ``grip_lever`` (0: the lever arm does not matter) and sigma_g = ``grip_std``.
        Slip scales with N_0 / N; N / N_0 below ``grip_min`` drops the object.
    reseat_std_m
        When the sticking pad changes, the object re-seats on the new pad's chain with
        each contact coordinate shifted by N(0, std) from the finger state the model
        predicts (the same (d_L, d_R)): the re-seat is not where the model says.
    encoder_offset_std_rad, encoder_drift_std_rad_s
        Encoder calibration: each finger's encoder reads its true angle plus an offset
        o + r t, with o ~ N(0, encoder_offset_std_rad) and r ~ N(0,
        encoder_drift_std_rad_s) drawn per run. The motor servos on its own encoder, so
        a position target is reached in encoder terms: the finger really goes to the
        target minus the offset.
    camera_focal_std, camera_principal_std_px, camera_height_std_m
        Camera calibration: the camera that renders the frames differs from the one the
        detector believes (``vfopt.vision.Camera``): focal lengths times (1 + N(0,
        camera_focal_std)) each, principal point moved by N(0, camera_principal_std_px)
        in u and v, distance to the object's top face plus N(0, camera_height_std_m);
        drawn per run.
    occlusion_rate_hz, occlusion_duration_s, occlusion_share
        Occlusion events: occluders (a finger edge, a blob, a glare spot,
        :class:`vfopt.vision.render.Occluder`) appear over the object marker at a Poisson
        rate, each for an exponentially distributed time of mean
        ``occlusion_duration_s``, hiding U(0, occlusion_share) of the marker's area
        (at most 0.75: a disc must fit inside the marker); drawn per run.
    """

    slip_bias: float = 0.06
    slip_std: float = 0.04
    roll_slip_std_m: float = 0.0005
    step_scale_std: float = 0.03
    position_noise_rad: float = math.radians(0.1)
    encoder_noise_rad: float = math.radians(0.02)
    quantum_rad: float = MOTOR_TICK_RAD
    switch_delay_s: float = 0.0
    switch_jitter_s: float = 0.05
    grip_min: float = 0.3
    grip_std: float = 0.0
    grip_lever: float = 0.0
    reseat_std_m: float = 0.0
    encoder_offset_std_rad: float = 0.0
    encoder_drift_std_rad_s: float = 0.0
    camera_focal_std: float = 0.0
    camera_principal_std_px: float = 0.0
    camera_height_std_m: float = 0.0
    occlusion_rate_hz: float = 0.0
    occlusion_duration_s: float = 0.5
    occlusion_share: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value)):
                raise ConfigError(f"expected a finite number, found {value!r}", key=f"faults.{f.name}")
            low, high = RANGES[f.name]
            if not low <= value <= high:
                raise ConfigError(f"expected a number in [{low:g}, {high:g}], found {value!r}",
                                  key=f"faults.{f.name}")

    @classmethod
    def none(cls) -> Faults:
        """An ideal hand: no slip, exact moves, exact encoders, friction switches on time."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, grip_min=0.0)

    @classmethod
    def hardware(cls) -> Faults:
        """The paper's hand, as far as feedforward's accuracy tells (docs/execution.md, "--faults hardware")."""
        return cls(
            slip_bias=-0.20,
            slip_std=0.20,
            roll_slip_std_m=0.002,
            step_scale_std=0.08,
            position_noise_rad=math.radians(0.3),
            encoder_noise_rad=math.radians(0.05),
            quantum_rad=MOTOR_TICK_RAD,
            switch_delay_s=-0.2,
            switch_jitter_s=0.5,
            grip_min=0.3,
            grip_std=0.15,
            grip_lever=1.0,
            reseat_std_m=0.002,
            encoder_offset_std_rad=math.radians(0.5),
            encoder_drift_std_rad_s=math.radians(0.005),
            camera_focal_std=0.02,
            camera_principal_std_px=5.0,
            camera_height_std_m=0.005,
            occlusion_rate_hz=0.1,
            occlusion_duration_s=1.0,
            occlusion_share=0.10,
        )

    def switch_range_s(self, nominal_s: float) -> tuple[float, float]:
        """(fastest, slowest) time from a friction command until the surface has switched."""
        fastest = nominal_s + self.switch_delay_s
        return max(0.0, fastest), max(0.0, fastest + self.switch_jitter_s)

    def with_values(self, items: Iterable[str], source: str = "--fault") -> Faults:
        """These faults with ``KEY=VALUE`` items applied (field names, values in the field's units)."""
        names = {f.name for f in fields(self)}
        changes: dict[str, float] = {}
        for item in items:
            key, sep, text = item.partition("=")
            key = key.strip()
            if not sep:
                raise ConfigError(f"expected KEY=VALUE, found {item!r}", source=source)
            if key not in names:
                raise ConfigError(f"expected a fault among {', '.join(sorted(names))}, found {key!r}", source=source)
            try:
                changes[key] = float(text)
            except ValueError:
                raise ConfigError(f"expected a number, found {text.strip()!r}", source=source, key=key) from None
        try:
            return replace(self, **changes)
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None


class FaultPreset(enum.Enum):
    """The named fault sets (``vfopt run --faults NAME``)."""

    DEFAULT = "default"
    NONE = "none"
    HARDWARE = "hardware"

    @classmethod
    def parse(cls, name: FaultPreset | str) -> FaultPreset:
        if isinstance(name, FaultPreset):
            return name
        try:
            return cls(name)
        except ValueError:
            known = ", ".join(p.value for p in cls)
            raise ConfigError(f"expected a fault set among {known}, found {name!r}", key="faults") from None

    def faults(self) -> Faults:
        if self is FaultPreset.NONE:
            return Faults.none()
        if self is FaultPreset.HARDWARE:
            return Faults.hardware()
        return Faults()


def fault_preset(name: FaultPreset | str, items: Iterable[str] = ()) -> Faults:
    """The fault set ``name`` (see :class:`FaultPreset`) with ``KEY=VALUE`` overrides."""
    return FaultPreset.parse(name).faults().with_values(items)
