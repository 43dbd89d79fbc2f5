"""What the bit-identity tests of the slide selection compare: a :class:`SlideChoice`'s every field."""

from __future__ import annotations

from vfopt.control import slides


def choice_fields(choice: slides.SlideChoice | None) -> tuple[object, ...] | None:
    """Every field of ``choice`` (arrays as lists), None for no choice."""
    if choice is None:
        return None
    return (choice.mode, choice.action, choice.estimate, choice.target, choice.theta_dot_rad, choice.delta_driver_rad,
            choice.predicted_velocity.tolist(), choice.residual, choice.jump.tolist(), choice.wanted_d_m)
