"""The simulator's fault sets by name, as :mod:`vfopt.sim.faults` offers them."""

from __future__ import annotations

from vfopt.errors import ConfigError
from vfopt.sim import Faults


def named_faults(value: str | Faults) -> Faults:
    """``value`` if it is a :class:`Faults`, else the fault set :func:`vfopt.sim.faults.fault_preset` names so.

    Raises :class:`ConfigError` (a ``ValueError``) for a name it does not offer.
    """
    from vfopt.sim.faults import fault_preset

    if isinstance(value, Faults):
        return value
    if not isinstance(value, str):
        raise ConfigError(f"expected a fault set's name or a Faults, found {value!r}", key="faults")
    return fault_preset(value)
