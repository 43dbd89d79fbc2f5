"""The real VF hand, and its emulation: the hardware side behind :class:`vfopt.backends.Hand`.

The stack, bottom up (DESIGN.md, REFERENCE.md section 7):

- a serial port: a USB adapter on the real hand, or a pseudo-terminal served by an
  emulated device (:mod:`vfopt.hardware.emulator`);
- dynamixel-sdk (the motors) and pyserial (the friction-servo microcontroller);
- one module per device: :mod:`~vfopt.hardware.dynamixel` (the two XM430 finger motors on
  one bus), :mod:`~vfopt.hardware.friction` (the link to the friction servos),
  :mod:`~vfopt.hardware.camera` (frame capture) with
  :mod:`~vfopt.hardware.camera_calibration` (intrinsics, their file, the ChArUco fit);
- :mod:`~vfopt.hardware.protocol2` (Dynamixel Protocol 2.0 as pure functions, what the
  motor emulator speaks and the tests check);
- :mod:`~vfopt.hardware.calibration` (finger angle <-> motor ticks) and
  :mod:`~vfopt.hardware.config` (``hardware/vf_hand.toml``);
- :mod:`~vfopt.hardware.hand`: :class:`HardwareHand`, the ``Hand`` backend.

Time comes from a :class:`~vfopt.hardware.clock.Clock`: the wall clock on the real hand,
a virtual clock that advances the simulated plant in the emulator, so an emulated run is
exact, repeatable and faster than real time while every command still crosses the
emulated serial bytes.

Nothing in :mod:`vfopt.planning` or :mod:`vfopt.control` imports this package. The device
libraries are optional (``pip install 'vfopt[hardware]'``); :func:`available` says
whether they are installed.
"""

from __future__ import annotations


def available() -> str | None:
    """None if the hardware drivers can run, otherwise why not and what to install."""
    missing = []
    try:
        import dynamixel_sdk  # noqa: F401
    except ImportError:
        missing.append("dynamixel-sdk")
    try:
        import serial  # noqa: F401
    except ImportError:
        missing.append("pyserial")
    if missing:
        return f"{' and '.join(missing)} not installed: pip install 'vfopt[hardware]'"
    return None
