"""The simulated hand: the true closed chain with faults, and a rendered camera.

- :mod:`~vfopt.sim.chain`: the chain driven by one finger (closed forms) and the roll table;
- :mod:`~vfopt.sim.plant`: one integration step of the plant (modes, slip, limits, faults);
- :mod:`~vfopt.sim.faults`: :class:`Faults`, what goes wrong and by how much;
- :mod:`~vfopt.sim.camera`: :class:`SimCamera`, rendered frames with latency and drops;
- :mod:`~vfopt.sim.hand`: :class:`SimHand`, the :class:`~vfopt.backends.Hand` backend.

Only :class:`SimCamera` needs OpenCV (it renders with :mod:`vfopt.vision.render`).
"""

from vfopt.sim.camera import CameraSettings, SimCamera
from vfopt.sim.faults import Faults
from vfopt.sim.hand import SimHand
from vfopt.sim.plant import Plant, PlantState

__all__ = ["CameraSettings", "Faults", "Plant", "PlantState", "SimCamera", "SimHand"]
