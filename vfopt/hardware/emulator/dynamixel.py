"""An emulated Dynamixel bus: XM430 motors answering Protocol 2.0 on a pseudo-terminal.

:class:`DynamixelEmulator` is a :class:`~vfopt.hardware.emulator.pty.SerialDevice` (serve
it with a :class:`~vfopt.hardware.emulator.pty.PtyServer`): it splits the host's bytes into
instruction packets (:mod:`vfopt.hardware.protocol2`: CRC-16, byte stuffing) and answers
as every :class:`EmulatedMotor` on the bus would:

- Ping (one ID, or broadcast: every motor in ID order), Read, Write, Sync Read (one
  status packet per motor, in the order asked), Fast Sync Read (one status packet for all),
  Sync Write (no answer), Reboot. Other instructions get an Instruction Error;
- a status packet carries the error number of the instruction (range, length, access:
  :meth:`EmulatedMotor.write`) and the Alert bit while the motor has a hardware error;
  Status Return Level decides which instructions are answered;
- the XM430 control table (:data:`vfopt.hardware.dynamixel.CONTROL_TABLE`) in memory,
  with the device's rules: whole registers only, read-only registers, EEPROM (Operating
  Mode, Current Limit, ...) writable only with torque off, a Goal Current within Current
  Limit, Indirect Data acting on the addresses its Indirect Addresses name;
- a hardware error (:meth:`EmulatedMotor.set_hardware_error`, e.g. overload) turns torque
  off when the Shutdown register has its bit, and only a Reboot clears it;
- the Bus Watchdog (:meth:`DynamixelEmulator.tick`): while a motor's torque is on and its
  watchdog is armed, an interval without instruction packets longer than the watchdog
  stops it where it is (goal position := present position, profile 0) and sets the
  register to -1; the goal registers are then refused with a Data Range Error until the
  host writes 0;
- a motor hears only a host talking at its Baud Rate (anything else is noise), so a scan
  over baud rates finds it at one.

Time (for the watchdog) comes from ``clock``, the emulated rig's virtual clock. What moves
the motors is outside: the rig (:mod:`vfopt.hardware.emulator.rig`) reads the goal
registers and writes the present ones, and ``on_read`` lets it refresh a motor's present
registers (an encoder reading) just before an instruction reads them.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable, Sequence

from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.protocol2 import (
    ALERT_BIT,
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketError,
    PacketReader,
    ProtocolError,
    fast_sync_read_status,
    parse_sync_write,
    status_packet,
)

log = logging.getLogger(__name__)

TABLE_SIZE = dxl.INDIRECT_DATA_1 + dxl.INDIRECT_SLOTS
"""Bytes of control table emulated (0..251; Indirect Address/Data 29-56 are not)."""
GOAL_REGISTERS = (dxl.GOAL_PWM, dxl.GOAL_CURRENT, dxl.GOAL_VELOCITY, dxl.GOAL_POSITION)
"""Refused while the Bus Watchdog has tripped."""
_BY_BYTE: dict[int, dxl.Register] = {
    register.address + k: register for register in dxl.CONTROL_TABLE if register.end <= TABLE_SIZE
    for k in range(register.size)
}
BAUD_CODES = {rate: code for code, rate in dxl.BAUD_RATES.items()}


class EmulatedMotor:
    """One XM430-W350: its control table and the device's rules for reading and writing it.

    Parameters
    ----------
    ident
        Its ID.
    baud
        Its Baud Rate (one of :data:`vfopt.hardware.dynamixel.BAUD_RATES`).
    model_number, firmware_version
        What a ping reports (firmware >= 45 answers Fast Sync Read).
    """

    def __init__(self, ident: int, *, baud: int = 57600, model_number: int = dxl.XM430_W350,
                 firmware_version: int = 48) -> None:
        if baud not in BAUD_CODES:
            raise ValueError(f"expected a baud rate in {sorted(BAUD_CODES)}, found {baud}")
        self.memory = bytearray(TABLE_SIZE)
        self._factory = {dxl.ID: ident, dxl.BAUD_RATE: BAUD_CODES[baud], dxl.MODEL_NUMBER: model_number,
                         dxl.FIRMWARE_VERSION: firmware_version}
        for register in dxl.CONTROL_TABLE:
            if register.end <= TABLE_SIZE:
                self.set(register, self._factory.get(register, register.initial))
        self.reboots = 0

    # -- raw access (the rig's side: no rules) ---------------------------------------
    @property
    def ident(self) -> int:
        return self.get(dxl.ID)

    @property
    def baud(self) -> int:
        return dxl.BAUD_RATES[self.get(dxl.BAUD_RATE)]

    def get(self, register: dxl.Register) -> int:
        return register.decode(bytes(self.memory[register.address: register.end]))

    def set(self, register: dxl.Register, value: int) -> None:
        self.memory[register.address: register.end] = register.encode(int(value))

    @property
    def torque(self) -> bool:
        return bool(self.get(dxl.TORQUE_ENABLE))

    @property
    def watchdog_tripped(self) -> bool:
        return self.get(dxl.BUS_WATCHDOG) < 0

    @property
    def hardware_error(self) -> int:
        return self.get(dxl.HARDWARE_ERROR_STATUS)

    def set_hardware_error(self, bits: int) -> None:
        """Report hardware error ``bits`` (e.g. ``HardwareError.OVERLOAD``); torque goes off if Shutdown says so."""
        self.set(dxl.HARDWARE_ERROR_STATUS, self.hardware_error | int(bits))
        if self.hardware_error & self.get(dxl.SHUTDOWN):
            self.set(dxl.TORQUE_ENABLE, 0)

    def trip_watchdog(self) -> None:
        """What the Bus Watchdog does when the host has been silent too long."""
        self.set(dxl.GOAL_POSITION, self.get(dxl.PRESENT_POSITION))
        self.set(dxl.PROFILE_VELOCITY, 0)
        self.set(dxl.PROFILE_ACCELERATION, 0)
        self.set(dxl.BUS_WATCHDOG, -1)

    def reboot(self) -> None:
        """RAM back to its factory values (torque off, errors cleared), EEPROM kept."""
        for register in dxl.CONTROL_TABLE:
            if register.area is dxl.Area.RAM and register.end <= TABLE_SIZE and register not in (
                    dxl.PRESENT_POSITION, dxl.PRESENT_INPUT_VOLTAGE, dxl.PRESENT_TEMPERATURE):
                self.set(register, register.initial)
        self.reboots += 1

    def status_error(self, number: int = 0) -> int:
        """The error byte of a status packet: ``number`` and the Alert bit while a hardware error is set."""
        return number | (ALERT_BIT if self.hardware_error else 0)

    # -- the host's side (the device's rules) ----------------------------------------
    def _resolve(self, address: int) -> int:
        """The address an access to ``address`` acts on (Indirect Data follows its Indirect Address)."""
        slot = address - dxl.INDIRECT_DATA_1
        if 0 <= slot < dxl.INDIRECT_SLOTS:
            return self.get(dxl.INDIRECT_ADDRESSES[slot])
        return address

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """(error number, data) of a read of ``length`` bytes at ``address``."""
        if length < 1 or address < 0 or address + length > TABLE_SIZE:
            return PacketError.ACCESS, b""
        out = bytearray()
        for a in range(address, address + length):
            target = self._resolve(a)
            out.append(self.memory[target] if 0 <= target < TABLE_SIZE else 0)
        return PacketError.NONE, bytes(out)

    def write(self, address: int, data: bytes) -> int:
        """Write ``data`` at ``address`` as the device would; returns the error number (0: written).

        Nothing is written unless all of it may be.
        """
        if not data or address < 0 or address + len(data) > TABLE_SIZE:
            return PacketError.ACCESS
        targets: dict[int, int] = {}
        for k, byte in enumerate(data):
            targets[self._resolve(address + k)] = byte
        registers: dict[dxl.Register, bytearray] = {}
        for target in sorted(targets):
            register = _BY_BYTE.get(target)
            if register is None:
                return PacketError.ACCESS
            registers.setdefault(register, bytearray(self.memory[register.address: register.end]))
            registers[register][target - register.address] = targets[target]
        for register in registers:
            covered = all(register.address + k in targets for k in range(register.size))
            if not covered:
                return PacketError.DATA_LENGTH
            if register.access is not dxl.Access.RW:
                return PacketError.ACCESS
            if register.area is dxl.Area.EEPROM and self.torque:
                return PacketError.ACCESS
        for register, raw in registers.items():
            error = self._check(register, register.decode(bytes(raw)), registers)
            if error:
                return error
        for register, raw in registers.items():
            self.memory[register.address: register.end] = raw
        return PacketError.NONE

    def _check(self, register: dxl.Register, value: int, batch: dict[dxl.Register, bytearray]) -> int:
        try:
            register.check(value)
        except ValueError:
            return PacketError.DATA_RANGE
        if register in GOAL_REGISTERS and self.watchdog_tripped:
            return PacketError.DATA_RANGE
        if register is dxl.BUS_WATCHDOG and value < 0:
            return PacketError.DATA_RANGE
        if register is dxl.GOAL_CURRENT and abs(value) > self._value(dxl.CURRENT_LIMIT, batch):
            return PacketError.DATA_LIMIT
        if register is dxl.PROFILE_VELOCITY and value > self._value(dxl.VELOCITY_LIMIT, batch):
            return PacketError.DATA_LIMIT
        if register is dxl.TORQUE_ENABLE and value and self.hardware_error & self.get(dxl.SHUTDOWN):
            return PacketError.RESULT_FAIL  # after a shutdown only a reboot turns torque on again
        return PacketError.NONE

    def _value(self, register: dxl.Register, batch: dict[dxl.Register, bytearray]) -> int:
        raw = batch.get(register)
        return register.decode(bytes(raw)) if raw is not None else self.get(register)


class DynamixelEmulator:
    """Several :class:`EmulatedMotor` on one bus, answering the host's packets (see the module docstring).

    Parameters
    ----------
    motors
        The motors on the bus (distinct IDs).
    clock
        Seconds now (the rig's virtual clock), for the Bus Watchdog; None: the watchdog
        never trips.
    on_read
        Called with a motor before an instruction reads its table (the rig refreshes the
        present registers there).
    """

    def __init__(self, motors: Iterable[EmulatedMotor], *, clock: Callable[[], float] | None = None,
                 on_read: Callable[[EmulatedMotor], None] | None = None) -> None:
        self.motors: dict[int, EmulatedMotor] = {}
        for motor in motors:
            if motor.ident in self.motors:
                raise ValueError(f"two motors with ID {motor.ident} on one bus")
            self.motors[motor.ident] = motor
        self.clock = clock
        self.on_read = on_read
        self.lock = threading.RLock()
        self.reader = PacketReader()
        self.handled: dict[str, int] = {}
        self.last_packet_s: float | None = None
        self.noise_bytes = 0

    def motor(self, ident: int) -> EmulatedMotor:
        return self.motors[ident]

    # -- SerialDevice ----------------------------------------------------------------
    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        with self.lock:
            listening = [m for m in self.motors.values() if baud is None or m.baud == baud]
            if not listening:
                self.noise_bytes += len(data)
                return []
            replies: list[bytes] = []
            for packet in self.reader.feed(data):
                self.last_packet_s = self.clock() if self.clock is not None else None
                name = _instruction_name(packet.instruction)
                self.handled[name] = self.handled.get(name, 0) + 1
                replies += self._handle(packet, listening)
            bad = self.reader.last_bad_id
            if bad is not None and bad != BROADCAST_ID:
                motor = next((m for m in listening if m.ident == bad), None)
                if motor is not None and motor.get(dxl.STATUS_RETURN_LEVEL) == 2:
                    replies.append(status_packet(bad, motor.status_error(PacketError.CRC)))
            return replies

    # -- time ------------------------------------------------------------------------
    def tick(self, now_s: float) -> list[int]:
        """Trip the watchdog of every motor whose host has been silent too long; the IDs tripped now."""
        tripped = []
        with self.lock:
            for motor in self.motors.values():
                limit = motor.get(dxl.BUS_WATCHDOG)
                if limit <= 0 or not motor.torque:
                    continue
                since = self.last_packet_s if self.last_packet_s is not None else now_s
                if now_s - since > limit * dxl.WATCHDOG_UNIT_S + 1e-9:
                    motor.trip_watchdog()
                    tripped.append(motor.ident)
                    log.info("motor %d: bus watchdog after %.3f s without a packet", motor.ident, now_s - since)
        return tripped

    def feed_watchdog(self, now_s: float) -> None:
        """Start the watchdog's interval at ``now_s`` (as if a packet had just arrived)."""
        with self.lock:
            self.last_packet_s = now_s

    # -- instructions ----------------------------------------------------------------
    def _handle(self, packet: Packet, listening: list[EmulatedMotor]) -> list[bytes]:
        ident, instruction, params = packet.ident, packet.instruction, packet.params
        broadcast = ident == BROADCAST_ID
        targets = [m for m in listening if broadcast or m.ident == ident]
        if not targets:
            return []
        try:
            if instruction == Instruction.PING:
                return [self._status(m, Instruction.PING, 0, self._ping_data(m))
                        for m in sorted(targets, key=lambda m: m.ident)]
            if instruction == Instruction.READ and not broadcast:
                return self._read(targets[0], params)
            if instruction == Instruction.WRITE:
                return self._write(targets, params, answer=not broadcast)
            if instruction == Instruction.REBOOT:
                for motor in targets:
                    motor.reboot()
                return [] if broadcast else [self._status(targets[0], instruction, 0)]
            if instruction in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ) and broadcast:
                return self._sync_read(listening, params, fast=instruction == Instruction.FAST_SYNC_READ)
            if instruction == Instruction.SYNC_WRITE and broadcast:
                _, _, data = parse_sync_write(params)
                for motor in listening:
                    if motor.ident in data:
                        self._write([motor], params[:2] + data[motor.ident], answer=False)
                return []
        except (ProtocolError, IndexError):
            return [] if broadcast else [self._status(targets[0], instruction, PacketError.DATA_LENGTH)]
        return [] if broadcast else [self._status(targets[0], instruction, PacketError.INSTRUCTION)]

    def _status(self, motor: EmulatedMotor, instruction: int, number: int, data: bytes = b"") -> bytes:
        return status_packet(motor.ident, motor.status_error(number), data)

    def _answers(self, motor: EmulatedMotor, instruction: int) -> bool:
        level = motor.get(dxl.STATUS_RETURN_LEVEL)
        if instruction == Instruction.PING:
            return True
        if instruction in (Instruction.READ, Instruction.SYNC_READ, Instruction.FAST_SYNC_READ):
            return level >= 1
        return level >= 2

    def _ping_data(self, motor: EmulatedMotor) -> bytes:
        return dxl.MODEL_NUMBER.encode(motor.get(dxl.MODEL_NUMBER)) + bytes([motor.get(dxl.FIRMWARE_VERSION)])

    def _refresh(self, motor: EmulatedMotor) -> None:
        if self.on_read is not None:
            self.on_read(motor)

    def _read(self, motor: EmulatedMotor, params: bytes) -> list[bytes]:
        address, length = params[0] | (params[1] << 8), params[2] | (params[3] << 8)
        self._refresh(motor)
        number, data = motor.read(address, length)
        return [self._status(motor, Instruction.READ, number, data)] if self._answers(motor, Instruction.READ) else []

    def _write(self, motors: list[EmulatedMotor], params: bytes, *, answer: bool) -> list[bytes]:
        address = params[0] | (params[1] << 8)
        replies = []
        for motor in motors:
            number = motor.write(address, bytes(params[2:]))
            if number:
                log.debug("motor %d refused a write at %d: %s", motor.ident, address, PacketError(number).words)
            if answer and self._answers(motor, Instruction.WRITE):
                replies.append(self._status(motor, Instruction.WRITE, number))
        return replies

    def _sync_read(self, listening: list[EmulatedMotor], params: bytes, *, fast: bool) -> list[bytes]:
        address, length = params[0] | (params[1] << 8), params[2] | (params[3] << 8)
        present = {m.ident: m for m in listening}
        blocks = []
        for ident in params[4:]:
            motor = present.get(ident)
            if motor is None or not self._answers(motor, Instruction.SYNC_READ):
                continue
            self._refresh(motor)
            number, data = motor.read(address, length)
            blocks.append((motor, number, data if not number else bytes(length)))
        if not blocks:
            return []
        if fast:
            return [fast_sync_read_status((m.ident, m.status_error(n), d) for m, n, d in blocks)]
        return [self._status(m, Instruction.SYNC_READ, n, d) for m, n, d in blocks]


def _instruction_name(code: int) -> str:
    try:
        return Instruction(code).name.lower()
    except ValueError:
        return f"0x{code:02x}"
