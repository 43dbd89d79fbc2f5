"""The friction-servo microcontroller, emulated: ``hardware/firmware/PROTOCOL.md``, byte for byte.

:class:`FrictionServoEmulator` is a :class:`~vfopt.hardware.emulator.pty.SerialDevice`:
a :class:`~vfopt.hardware.emulator.pty.PtyServer` serves it on a pseudo-terminal that
:class:`vfopt.hardware.friction.FrictionLink` opens like the Arduino's USB port. Its
line handling mirrors ``hardware/firmware/vf_friction/vf_friction.ino`` step for step
(the same checks in the same order, the same replies), so a test of the emulator is a
test of the firmware's logic; ``tests/hardware/test_friction.py`` replays every example
of PROTOCOL.md against it.

The servos give no feedback, so the emulator, like the firmware, only records what it
commands (:attr:`FrictionServoEmulator.commanded`) and tells ``on_set`` (the emulated
rig passes the plant's friction command). A ``SET`` is applied before its ``ACK`` is
returned, so a host that has its acknowledgement knows the plant has the command.

Faults: ``never_ack`` (a hung microcontroller, or one with other firmware: every line
is read and ignored, nothing is applied or answered); dropped, corrupted and late
replies and a vanishing port come from the :class:`PtyServer`'s ``LinkFaults``.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence

from vfopt.hardware.clock import Clock, MonotonicClock
from vfopt.model.state import Friction

log = logging.getLogger(__name__)

NAME = "vf_friction"
VERSION = 1
MAX_LINE = 63
"""Longest line (checksum included, newline excluded) the firmware's buffer holds."""
WATCHDOG_S = 1.0
"""The firmware's WATCHDOG_MS: both surfaces go high after this long without an acknowledged command."""
MAX_SEQ = 65535

_HIGH, _LOW = Friction.HIGH, Friction.LOW
_WORD = {Friction.HIGH: "high", Friction.LOW: "low"}
_HEX = "0123456789ABCDEF"


class FrictionServoEmulator:
    """The firmware of ``hardware/firmware/vf_friction`` as a :class:`SerialDevice`.

    Parameters
    ----------
    on_set
        Called with (left, right) whenever a ``SET`` is accepted, and when the watchdog
        puts both surfaces high.
    never_ack
        Ignore every line (see the module docstring).
    baud
        The firmware's baud rate; bytes from a host whose port is set to another rate are
        noise and are ignored.
    clock
        The time the watchdog runs on (default: the wall clock); the emulated rig passes
        its virtual clock and calls :meth:`poll` when time passes.
    watchdog_s
        The firmware's watchdog (0: off).
    """

    def __init__(
        self,
        on_set: Callable[[Friction, Friction], None] | None = None,
        *,
        never_ack: bool = False,
        baud: int = 115200,
        clock: Clock | None = None,
        watchdog_s: float = WATCHDOG_S,
    ) -> None:
        self.on_set = on_set
        self.never_ack = never_ack
        self.baud = baud
        self.clock = clock or MonotonicClock()
        self.watchdog_s = watchdog_s
        self.commanded: tuple[Friction, Friction] = (_HIGH, _HIGH)  # setup(): both high before any line
        self.lines_received = 0
        self.sets_applied = 0
        self.watchdog_trips = 0
        self._line = bytearray()
        self._overflow = False
        self._last_ack_s: float | None = None
        self._lock = threading.Lock()

    # -- SerialDevice ----------------------------------------------------------------
    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        """Consume the host's bytes; one reply per completed line (none for an empty one)."""
        if baud is not None and baud != self.baud:
            log.debug("emulated friction servos: %d bytes at %d baud, expected %d: noise", len(data), baud, self.baud)
            return []
        replies = []
        with self._lock:
            self._watchdog()
            for byte in data:  # loop(): one byte at a time, as Serial.read() gives them
                if byte == 0x0D:  # '\r' is ignored
                    continue
                if byte != 0x0A:
                    if len(self._line) < MAX_LINE:
                        self._line.append(byte)
                    else:
                        self._overflow = True
                    continue
                line, overflow = bytes(self._line), self._overflow
                self._line.clear()
                self._overflow = False
                self.lines_received += 1
                if self.never_ack:
                    continue
                reply = self._handle(line, overflow)
                if reply is not None:
                    replies.append(reply)
        return replies

    def poll(self) -> None:
        """Let the watchdog act at the clock's present time (the firmware checks it in every loop())."""
        with self._lock:
            self._watchdog()

    # -- the firmware's logic ----------------------------------------------------------
    def _handle(self, line: bytes, overflow: bool) -> bytes | None:
        """handleLine(): checksum, tokens, sequence number, command, arguments, in that order."""
        if overflow:
            return self._reply("NAK", "-", "too_long")
        if not line:
            return None
        star = line.rfind(b"*")
        if b"\0" in line or star < 0 or len(line) - star != 3 or not _valid_checksum(line[:star], line[star + 1:]):
            return self._reply("NAK", "-", "checksum")
        tokens = line[:star].decode("latin-1").split(" ")
        if len(tokens) > 4 or any(not t for t in tokens):
            return self._reply("NAK", "-", "syntax")
        seq = _sequence(tokens[1]) if len(tokens) > 1 else None
        if seq is None:
            return self._reply("NAK", "-", "syntax")
        command, args = tokens[0], tokens[2:]
        if command == "HELLO" and not args:
            return self._ack(seq, f"HELLO {NAME} {VERSION} watchdog_ms={round(self.watchdog_s * 1000)}")
        if command == "QUERY" and not args:
            return self._ack(seq, "QUERY")
        if command == "SET":
            if len(args) != 2 or args[0] not in ("left=high", "left=low") or args[1] not in ("right=high", "right=low"):
                return self._reply("NAK", seq, "syntax")
            left = _HIGH if args[0] == "left=high" else _LOW
            right = _HIGH if args[1] == "right=high" else _LOW
            if left is _LOW and right is _LOW:
                return self._reply("NAK", seq, "low_low")
            if {self.commanded, (left, right)} == {(_HIGH, _LOW), (_LOW, _HIGH)}:
                return self._reply("NAK", seq, "swap")
            self._command(left, right)
            return self._ack(seq, "SET")
        if command in ("HELLO", "QUERY"):
            return self._reply("NAK", seq, "syntax")
        return self._reply("NAK", seq, "unknown")

    def _ack(self, seq: str, what: str) -> bytes:
        self._last_ack_s = self.clock.now()
        return self._reply("ACK", seq, what)

    def _reply(self, kind: str, seq: str, what: str) -> bytes:
        left, right = self.commanded
        body = f"{kind} {seq} {what} left={_WORD[left]} right={_WORD[right]}".encode("ascii")
        return body + b"*" + _checksum_hex(body) + b"\n"

    def _command(self, left: Friction, right: Friction) -> None:
        self.commanded = (left, right)
        self.sets_applied += 1
        if self.on_set is not None:
            self.on_set(left, right)

    def _watchdog(self) -> None:
        if self.watchdog_s <= 0 or self._last_ack_s is None or self.commanded == (_HIGH, _HIGH):
            return
        if self.clock.now() - self._last_ack_s > self.watchdog_s:
            log.info("emulated friction servos: no command for %.3f s, both surfaces high", self.watchdog_s)
            self.watchdog_trips += 1
            self._command(_HIGH, _HIGH)


def _checksum_hex(body: bytes) -> bytes:
    total = 0
    for byte in body:
        total ^= byte
    return (_HEX[total >> 4] + _HEX[total & 0x0F]).encode("ascii")


def _valid_checksum(body: bytes, digits: bytes) -> bool:
    return digits == _checksum_hex(body)


def _sequence(token: str) -> str | None:
    """The sequence number as the firmware echoes it (1 to 5 digits, at most 65535), or None."""
    if not (1 <= len(token) <= 5 and all("0" <= c <= "9" for c in token)):
        return None
    value = int(token)
    return str(value) if value <= MAX_SEQ else None
