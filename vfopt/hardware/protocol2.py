r"""The Dynamixel Protocol 2.0 wire format: packets, CRC-16 and byte stuffing, as pure functions.

An instruction packet (host to device) and a status packet (device to host) are

.. code-block:: text

    FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAM ... | CRC_L CRC_H
    FF FF FD 00 | ID | LEN_L LEN_H | 0x55 | ERR | PARAM ... | CRC_L CRC_H

with LEN the number of bytes after it (instruction, parameters and the CRC; the error
byte counts as a parameter of a status packet), little-endian. The CRC is CRC-16 with
the polynomial :math:`x^{16} + x^{15} + x^2 + 1` (0x8005), initial value 0, no
reflection, over every byte from the first header byte to the last parameter.

Byte stuffing keeps a header out of the body: wherever ``FF FF FD`` appears in the
instruction and parameters, an extra ``FD`` follows it (LEN and CRC are computed after
stuffing); a receiver removes it after checking the CRC. The status packet of a Fast
Sync Read is not stuffed: it is one packet whose parameters are, per device,
``ERR ID DATA... CRC_L CRC_H``, the CRC of device i being the CRC of the whole packet up
to that point (the last device's is the packet's own CRC).

This module is what the emulator (:mod:`vfopt.hardware.emulator.dynamixel`) speaks and
what the tests check against ROBOTIS's documented packets; the driver
(:mod:`vfopt.hardware.dynamixel`) talks through dynamixel-sdk, which has its own codec,
and takes only the names of instructions and errors from here.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from vfopt.errors import VfoptError

HEADER = b"\xff\xff\xfd\x00"
"""The four bytes every packet starts with (three header bytes and the reserved 0x00)."""
BROADCAST_ID = 0xFE
MAX_ID = 0xFC
"""Largest device ID (0xFD and 0xFF are never IDs: they would look like a header)."""
MIN_PACKET = 10
"""Header, ID, length, instruction and CRC: the shortest instruction packet."""
CRC_POLYNOMIAL = 0x8005


class Instruction(enum.IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class PacketError(enum.IntEnum):
    """The error number of a status packet (its low seven bits)."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07

    @property
    def words(self) -> str:
        return _ERROR_WORDS[self]


_ERROR_WORDS = {
    PacketError.NONE: "no error",
    PacketError.RESULT_FAIL: "result fail: the device failed to process the instruction",
    PacketError.INSTRUCTION: "instruction error: an undefined instruction, or Action without Reg Write",
    PacketError.CRC: "CRC error: the instruction packet's CRC did not match",
    PacketError.DATA_RANGE: "data range error: a value outside the register's range",
    PacketError.DATA_LENGTH: "data length error: fewer bytes than the register holds",
    PacketError.DATA_LIMIT: "data limit error: a value beyond the register's limit",
    PacketError.ACCESS: "access error: a read-only or undefined address, or EEPROM written with torque on",
}

ALERT_BIT = 0x80
"""Set in a status packet's error byte while the device has a hardware error (see its Hardware Error Status)."""


def describe_error(error: int) -> str:
    """A status packet's error byte in words ("" when it is 0)."""
    parts = []
    number = error & ~ALERT_BIT
    if number:
        try:
            parts.append(PacketError(number).words)
        except ValueError:
            parts.append(f"unknown error number {number}")
    if error & ALERT_BIT:
        parts.append("alert: the device has a hardware error (read its Hardware Error Status)")
    return "; ".join(parts)


class ProtocolError(VfoptError, ValueError):
    """Bytes that are not a valid Protocol 2.0 packet (bad header, length or CRC)."""


# ---------------------------------------------------------------------------------------
# CRC and stuffing
# ---------------------------------------------------------------------------------------


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLYNOMIAL) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 (polynomial 0x8005, MSB first, initial ``crc``) of ``data``."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert a 0xFD after every FF FF FD in ``body`` (instruction and parameters).

    The pattern is looked for in the packet as sent, so the header's last bytes count:
    a body starting ``FD`` after the ID and length cannot form one, and only bytes of the
    body are examined.
    """
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the 0xFD that :func:`stuff` inserted (FF FF FD FD -> FF FF FD)."""
    out = bytearray()
    i = 0
    while i < len(body):
        byte = body[i]
        out.append(byte)
        if byte == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF and i + 1 < len(body) \
                and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed byte
        i += 1
    return bytes(out)


# ---------------------------------------------------------------------------------------
# Packets
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Packet:
    """A decoded packet: ``params`` unstuffed; for a status packet ``params[0]`` is the error byte."""

    ident: int
    instruction: int
    params: bytes = b""

    @property
    def is_status(self) -> bool:
        return self.instruction == Instruction.STATUS

    @property
    def error(self) -> int:
        """The error byte of a status packet."""
        if not self.is_status or not self.params:
            raise ProtocolError(f"not a status packet: instruction 0x{self.instruction:02X}")
        return self.params[0]

    @property
    def data(self) -> bytes:
        """The parameters of a status packet after its error byte."""
        return self.params[1:] if self.is_status else self.params


def encode(ident: int, instruction: int, params: bytes = b"", *, stuffing: bool = True) -> bytes:
    """The bytes of a packet (stuffed unless ``stuffing`` is False, as for a Fast Sync Read status)."""
    if not 0 <= ident <= BROADCAST_ID or ident == 0xFD:
        raise ProtocolError(f"expected an ID in 0..252 or 254, found {ident}")
    body = bytes([instruction]) + bytes(params)
    if stuffing:
        body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([ident, length & 0xFF, length >> 8])
    crc = crc16(head + body)
    return head + body + bytes([crc & 0xFF, crc >> 8])


def instruction_packet(ident: int, instruction: Instruction, params: bytes = b"") -> bytes:
    return encode(ident, instruction, params)


def status_packet(ident: int, error: int = 0, data: bytes = b"") -> bytes:
    return encode(ident, Instruction.STATUS, bytes([error]) + bytes(data))


def decode(packet: bytes) -> Packet:
    """Decode one whole packet (header to CRC); raises :class:`ProtocolError` if it is not one.

    The Fast Sync Read status packet (ID 0xFE, not stuffed) is decoded without unstuffing.
    """
    if len(packet) < MIN_PACKET or packet[:4] != HEADER:
        raise ProtocolError(f"expected a packet starting FF FF FD 00, found {packet[:4].hex(' ')}")
    length = packet[5] | (packet[6] << 8)
    if len(packet) != 7 + length or length < 3:
        raise ProtocolError(f"expected {7 + length} bytes for LEN {length}, found {len(packet)}")
    crc = packet[-2] | (packet[-1] << 8)
    computed = crc16(packet[:-2])
    if crc != computed:
        raise ProtocolError(f"CRC mismatch: the packet says 0x{crc:04X}, its bytes give 0x{computed:04X}")
    ident, instruction = packet[4], packet[7]
    params = packet[8:-2]
    fast_status = instruction == Instruction.STATUS and ident == BROADCAST_ID
    if not fast_status:
        params = unstuff(params)
    return Packet(ident, instruction, bytes(params))


class PacketReader:
    """Split a byte stream into packets, as a device on the bus does.

    :meth:`feed` keeps a partial packet for the next call; bytes before a header are
    skipped; a packet with a bad CRC is dropped and counted in :attr:`bad_crc` (with its
    ID, so a device may answer it with a CRC error).
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.bad_crc = 0
        self.skipped = 0
        self.last_bad_id: int | None = None

    def feed(self, data: bytes) -> list[Packet]:
        buf = self._buffer
        buf.extend(data)
        packets: list[Packet] = []
        self.last_bad_id = None
        while True:
            start = _find_header(buf)
            if start < 0:
                keep = 3 if len(buf) >= 3 else len(buf)  # a header may be split
                self.skipped += len(buf) - keep
                del buf[: len(buf) - keep]
                return packets
            if start:
                self.skipped += start
                del buf[:start]
            if len(buf) < 7:
                return packets
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > 1024:
                self.skipped += 1
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                return packets
            raw = bytes(buf[:total])
            try:
                packets.append(decode(raw))
                del buf[:total]
            except ProtocolError:
                self.bad_crc += 1
                self.last_bad_id = raw[4]
                del buf[:1]  # resynchronise on the next header


def _find_header(buf: bytearray) -> int:
    # A stuffed body holds FF FF FD FD, never FF FF FD 00: the reserved byte tells them apart.
    return buf.find(HEADER)


# ---------------------------------------------------------------------------------------
# Instruction parameters and their replies
# ---------------------------------------------------------------------------------------


def u16(value: int) -> bytes:
    return bytes([value & 0xFF, (value >> 8) & 0xFF])


def read_params(address: int, length: int) -> bytes:
    return u16(address) + u16(length)


def write_params(address: int, data: bytes) -> bytes:
    return u16(address) + bytes(data)


def sync_read_params(address: int, length: int, ids: Sequence[int]) -> bytes:
    return u16(address) + u16(length) + bytes(ids)


def sync_write_params(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    out = bytearray(u16(address) + u16(length))
    for ident, chunk in data.items():
        if len(chunk) != length:
            raise ProtocolError(f"expected {length} bytes for ID {ident}, found {len(chunk)}")
        out.append(ident)
        out.extend(chunk)
    return bytes(out)


def parse_sync_write(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """(address, length, {id: data}) of a Sync Write's parameters."""
    if len(params) < 4:
        raise ProtocolError(f"expected at least 4 parameter bytes, found {len(params)}")
    address = params[0] | (params[1] << 8)
    length = params[2] | (params[3] << 8)
    body = params[4:]
    if length == 0 or len(body) % (length + 1):
        raise ProtocolError(f"expected groups of 1 + {length} bytes, found {len(body)} bytes")
    data = {body[i]: bytes(body[i + 1: i + 1 + length]) for i in range(0, len(body), length + 1)}
    return address, length, data


def fast_sync_read_status(replies: Iterable[tuple[int, int, bytes]]) -> bytes:
    """The single status packet of a Fast Sync Read: ``replies`` = (id, error, data) per device.

    Not stuffed; each device's block ends with the CRC of the packet so far (module docstring).
    """
    items = list(replies)
    if not items:
        raise ProtocolError("expected at least one device in a Fast Sync Read reply")
    length = 1 + sum(len(data) + 4 for _, _, data in items)
    out = bytearray(HEADER + bytes([BROADCAST_ID, length & 0xFF, length >> 8, Instruction.STATUS]))
    for ident, error, data in items:
        out.append(error)
        out.append(ident)
        out.extend(data)
        crc = crc16(out)
        out.extend((crc & 0xFF, crc >> 8))
    return bytes(out)


def parse_fast_sync_read(packet: Packet, length: int) -> list[tuple[int, int, bytes]]:
    """(id, error, data) per device of a decoded Fast Sync Read status (``length`` data bytes each)."""
    params = packet.params
    block = length + 4
    if packet.ident != BROADCAST_ID or not packet.is_status or (len(params) + 2) % block:
        raise ProtocolError(f"not a Fast Sync Read status for {length} bytes per device")
    out = []
    for i in range(0, len(params), block):
        out.append((params[i + 1], params[i], bytes(params[i + 2: i + 2 + length])))
    return out
