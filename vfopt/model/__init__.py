"""The VF hand's kinematic model: geometry, states, modes, closed-form chains, the roll."""

from vfopt.model import kinematics, roll
from vfopt.model.geometry import REFERENCE_HAND, REFERENCE_OBJECT, AngleRange, HandGeometry, Rectangle
from vfopt.model.kinematic_model import SLIDING_MODES, KinematicModel
from vfopt.model.state import (
    SLIDE_ACTIONS,
    Action,
    Configuration,
    FingerState,
    Friction,
    Mode,
    ObjectPose,
)

__all__ = [
    "REFERENCE_HAND",
    "REFERENCE_OBJECT",
    "SLIDE_ACTIONS",
    "SLIDING_MODES",
    "Action",
    "AngleRange",
    "Configuration",
    "FingerState",
    "Friction",
    "HandGeometry",
    "KinematicModel",
    "Mode",
    "ObjectPose",
    "Rectangle",
    "kinematics",
    "roll",
]
