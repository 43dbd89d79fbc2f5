"""Emulated devices of the VF hand, served on pseudo-terminals and driven by the simulator.

- :mod:`~vfopt.hardware.emulator.pty`: :class:`PtyServer`, one emulated device on a
  pseudo-terminal (``os.openpty``), with seeded link faults (dropped, corrupted and late
  replies, a port that vanishes);
- :mod:`~vfopt.hardware.emulator.friction`: :class:`FrictionServoEmulator`, the friction-servo
  microcontroller speaking ``hardware/firmware/PROTOCOL.md``;
- :mod:`~vfopt.hardware.emulator.dynamixel`: :class:`DynamixelEmulator`, XM430 motors on one
  bus answering Dynamixel Protocol 2.0 (:mod:`vfopt.hardware.protocol2`);
- :mod:`~vfopt.hardware.emulator.rig`: :class:`EmulatedRig`, the simulated plant behind the
  emulated devices on a virtual clock, and :func:`make_emulated_hand`, a
  :class:`~vfopt.hardware.hand.HardwareHand` over them.

The device emulators speak, byte for byte, what the real devices speak, so dynamixel-sdk's
own ``PortHandler`` and pyserial open the pseudo-terminals like real ports.
"""
