"""The host's link to the friction-servo microcontroller (``hardware/firmware/PROTOCOL.md``).

:class:`FrictionLink` speaks protocol version 1 over pyserial: one ASCII line per
command (``HELLO``, ``QUERY``, ``SET left=... right=...``) with a sequence number and an
XOR checksum, one acknowledged reply per line, bounded retransmissions on a missing,
damaged or stale reply, and a :class:`CommunicationError` naming the port when none
comes. PROTOCOL.md is the reference; this module's docstrings only point to it.

The servos give no feedback (REFERENCE.md section 7), so the link times the switch on
the host: after the acknowledgement of a ``SET`` that changes the configuration, the
previous configuration is taken to be in force for ``switch_s`` more seconds, then the
new one (:meth:`FrictionLink.in_force`), on the :class:`~vfopt.hardware.clock.Clock`
passed in. Per-attempt timeouts are wall time: they are how the host notices a dead
device, also under the emulator's virtual clock.

It refuses, before anything is sent, what :func:`vfopt.backends.check_friction_change`
refuses: {low, low}, and a change of the held finger that does not go through
{high, high}.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields
from types import TracebackType
from typing import Any

from vfopt.backends import SAFE_FRICTION, check_friction_change
from vfopt.errors import CommunicationError, ConfigError
from vfopt.hardware.clock import Clock, MonotonicClock
from vfopt.model.state import Friction

log = logging.getLogger(__name__)

DEVICE = "friction servos"
"""How errors name the device."""
PROTOCOL_NAME = "vf_friction"
PROTOCOL_VERSION = 1
SEQ_MODULO = 65536
READ_POLL_S = 0.01
"""Longest a single serial read blocks, so a deadline is kept to within this."""

_WORD = {Friction.HIGH: "high", Friction.LOW: "low"}
_LEVEL = {"high": Friction.HIGH, "low": Friction.LOW}
_RETRANSMIT_ERRORS = ("checksum", "too_long")
_PROTOCOL_ERRORS = ("syntax", "unknown")
_REFUSALS = ("low_low", "swap")


def checksum(body: bytes) -> str:
    """PROTOCOL.md's checksum: the XOR of every byte of ``body``, two upper-case hex digits."""
    total = 0
    for byte in body:
        total ^= byte
    return f"{total:02X}"


def frame(body: str) -> bytes:
    """``body`` as a line on the wire: ``body*CC\\n``."""
    data = body.encode("ascii")
    return data + b"*" + checksum(data).encode("ascii") + b"\n"


def state_words(left: Friction, right: Friction) -> str:
    """``left=<level> right=<level>``: both fingers named, left first, always."""
    return f"left={_WORD[left]} right={_WORD[right]}"


@dataclass(frozen=True, slots=True)
class Reply:
    """One parsed reply line: ``ACK`` or ``NAK``, its sequence number (None for ``-``), what, and the state."""

    ok: bool
    seq: int | None
    what: tuple[str, ...]
    state: tuple[Friction, Friction]


def parse_reply(line: bytes) -> Reply | None:
    """A reply line (without its LF) parsed, or None if its checksum or grammar is wrong."""
    line = line.rstrip(b"\r")
    star = line.rfind(b"*")
    if star < 0 or line[star + 1:] != checksum(line[:star]).encode("ascii"):
        return None
    try:
        tokens = line[:star].decode("ascii").split(" ")
    except UnicodeDecodeError:
        return None
    if len(tokens) < 5 or tokens[0] not in ("ACK", "NAK"):
        return None
    left, right = tokens[-2], tokens[-1]
    if not (left.startswith("left=") and right.startswith("right=")):
        return None
    levels = (_LEVEL.get(left[5:]), _LEVEL.get(right[6:]))
    if levels[0] is None or levels[1] is None:
        return None
    seq_token = tokens[1]
    if seq_token == "-":
        seq = None
    elif seq_token.isdigit() and len(seq_token) <= 5:
        seq = int(seq_token)
    else:
        return None
    return Reply(tokens[0] == "ACK", seq, tuple(tokens[2:-2]), (levels[0], levels[1]))


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """What ``HELLO`` says: the firmware's protocol name and version, and its watchdog."""

    name: str
    version: int
    watchdog_ms: int


@dataclass(frozen=True, slots=True)
class LinkStats:
    """What crossed the link: lines each way and what went wrong (a snapshot).

    ``retries``: retransmissions; ``timeouts``: attempts that got no reply in time;
    ``corrupted``: reply lines with a bad checksum or grammar; ``stale``: replies with
    another sequence number; ``refused``: ``NAK`` replies.
    """

    packets_sent: int = 0
    packets_received: int = 0
    retries: int = 0
    timeouts: int = 0
    corrupted: int = 0
    stale: int = 0
    refused: int = 0


class _NoAcknowledgement(CommunicationError):
    """Every attempt of a command went unanswered (or was answered damaged): the retries ran out."""

    def __init__(self, detail: str, *, device: str, port: str) -> None:
        self.detail = detail
        super().__init__(detail, device=device, port=port)


class FrictionLink:
    """The friction servos over a serial port (PROTOCOL.md); a context manager.

    Parameters
    ----------
    port
        The microcontroller's serial port (``/dev/vf-hand-friction`` with the udev rule).
    baud
        Its baud rate (the sketch's ``BAUD``).
    clock
        Where switch times are kept and waits happen (default: the wall clock).
    switch_s
        How long a surface takes to switch after an acknowledged ``SET``.
    timeout_s
        Per-attempt wait for a reply (wall time).
    retries
        Retransmissions after the first attempt before a :class:`CommunicationError`.
    boot_s
        How long :meth:`open` keeps sending ``HELLO`` while the board boots (wall time).

    Nothing is opened until :meth:`open` (or ``with``).
    """

    def __init__(
        self,
        port: str,
        *,
        baud: int = 115200,
        clock: Clock | None = None,
        switch_s: float = 0.5,
        timeout_s: float = 0.1,
        retries: int = 3,
        boot_s: float = 3.0,
    ) -> None:
        if not (timeout_s > 0 and switch_s >= 0 and boot_s >= 0):
            raise ConfigError(
                f"expected timeout_s > 0, switch_s >= 0 and boot_s >= 0, found {timeout_s!r}, {switch_s!r}, {boot_s!r}"
            )
        if not (isinstance(retries, int) and retries >= 0):
            raise ConfigError(f"expected retries to be an integer >= 0, found {retries!r}", key="retries")
        self.port = port
        self.baud = baud
        self.clock = clock or MonotonicClock()
        self.switch_s = float(switch_s)
        self.timeout_s = float(timeout_s)
        self.retries = retries
        self.boot_s = float(boot_s)
        self.info: DeviceInfo | None = None
        self._serial: Any = None
        self._buffer = bytearray()
        self._seq = 0
        self._commanded = SAFE_FRICTION
        self._before = SAFE_FRICTION
        self._complete_at = -float("inf")
        self._counts = {f.name: 0 for f in fields(LinkStats)}

    # -- life ------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port, greet the device (retrying while it boots) and leave both surfaces high.

        Raises :class:`CommunicationError` if the port cannot be opened, nothing answers
        within ``boot_s``, or the device speaks another protocol.
        """
        if self._serial is not None:
            return
        try:
            import serial
        except ImportError as exc:  # pragma: no cover - the hardware extra is missing
            raise CommunicationError("pyserial is not installed: pip install 'vfopt[hardware]'",
                                     device=DEVICE, port=self.port) from exc
        try:
            self._serial = serial.Serial(self.port, self.baud, timeout=min(READ_POLL_S, self.timeout_s),
                                         write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise CommunicationError(f"cannot open the port: {exc}", device=DEVICE, port=self.port) from None
        self._buffer.clear()
        try:
            reply = self._hello_while_booting()
            self._check_hello(reply)
            self._commanded = self._before = reply.state
            self._complete_at = -float("inf")
            if reply.state != SAFE_FRICTION:
                log.warning("%s on %s: found %s on opening; setting both surfaces high", DEVICE, self.port,
                            state_words(*reply.state))
                self.set(*SAFE_FRICTION)
                self.wait_in_force()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Close the port (idempotent). It does not switch anything: leaving the hand safe is the hand's job."""
        port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a vanished port may fail; it is closed either way
                log.debug("closing %s failed", self.port, exc_info=True)

    def __enter__(self) -> FrictionLink:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    # -- commands ----------------------------------------------------------------------
    def set(self, left: Friction, right: Friction) -> None:
        """Command both surfaces and wait for the acknowledgement (PROTOCOL.md, "What the host does").

        Refuses (:class:`ConfigError`, nothing sent) what
        :func:`~vfopt.backends.check_friction_change` refuses. A configuration that
        lowers a surface while a previous switch is under way first waits
        (:meth:`wait_in_force`) for it. When the acknowledged configuration differs
        from the previous one, it is in force ``switch_s`` later (:meth:`in_force`).

        Raises
        ------
        ConfigError
            A refused change (by the host, or by the device: ``NAK low_low`` / ``swap``).
        CommunicationError
            No acknowledgement after the retries, a protocol mismatch, or a failed port.
        """
        target = (Friction(left), Friction(right))
        check_friction_change(self._commanded, target)
        if Friction.LOW in target and target != self._commanded and self.clock.now() < self._complete_at:
            self.wait_in_force()
        reply = self._transact("SET", state_words(*target))
        if not reply.ok:
            self._adopt(reply.state, "refused a SET")
            raise ConfigError(
                f"the microcontroller refused {state_words(*target)} ({reply.what[0]}); it commands "
                f"{state_words(*reply.state)}",
                source=self.port,
            )
        self._adopt(reply.state, None)

    def query(self) -> tuple[Friction, Friction]:
        """One round trip: what the microcontroller says it commands (adopted if it differs, with a warning)."""
        reply = self._transact("QUERY")
        self._adopt(reply.state, "reports another configuration than the host set (watchdog or reset?)")
        return reply.state

    def hello(self) -> DeviceInfo:
        """One ``HELLO`` round trip: the firmware's name, protocol version and watchdog."""
        reply = self._transact("HELLO")
        self._check_hello(reply)
        assert self.info is not None
        return self.info

    # -- what is in force --------------------------------------------------------------
    @property
    def commanded(self) -> tuple[Friction, Friction]:
        """The configuration last acknowledged by the microcontroller."""
        return self._commanded

    @property
    def complete_at(self) -> float:
        """Clock time at which the last switch is physically complete (-inf: none under way)."""
        return self._complete_at

    def in_force(self) -> tuple[Friction, Friction]:
        """What the host may assume is physically in force now.

        The configuration in force before the last acknowledged change, until
        ``switch_s`` after its acknowledgement; then the new one. (HIGH, HIGH) after
        :meth:`open`.
        """
        return self._commanded if self.clock.now() >= self._complete_at else self._before

    def wait_in_force(self) -> None:
        """Sleep (on the clock) until the last switch is physically complete."""
        left = self._complete_at - self.clock.now()
        if left > 0:
            self.clock.sleep(left)

    @property
    def stats(self) -> LinkStats:
        return LinkStats(**self._counts)

    # -- internals ---------------------------------------------------------------------
    def _adopt(self, state: tuple[Friction, Friction], surprise: str | None) -> None:
        """Record ``state`` as the device's; a change starts a switch timed from now."""
        if state == self._commanded:
            return
        if surprise is not None:
            log.warning("%s on %s %s: %s, expected %s", DEVICE, self.port, surprise, state_words(*state),
                        state_words(*self._commanded))
        now = self.clock.now()
        self._before = self._commanded if now >= self._complete_at else self._before
        self._commanded = state
        self._complete_at = now + self.switch_s

    def _check_hello(self, reply: Reply) -> None:
        what = reply.what
        ok = (len(what) == 4 and what[0] == "HELLO" and what[3].startswith("watchdog_ms=")
              and what[3][12:].isdigit())
        if not ok or what[1] != PROTOCOL_NAME or what[2] != str(PROTOCOL_VERSION):
            raise CommunicationError(
                f"expected the {PROTOCOL_NAME} protocol version {PROTOCOL_VERSION} (hardware/firmware/PROTOCOL.md), "
                f"found a device that answers HELLO with {' '.join(what)!r}",
                device=DEVICE,
                port=self.port,
            )
        self.info = DeviceInfo(what[1], int(what[2]), int(what[3][12:]))

    def _hello_while_booting(self) -> Reply:
        """``HELLO`` until answered: opening an Uno's port resets it, and its bootloader loses lines."""
        deadline = time.monotonic() + self.boot_s
        while True:
            try:
                return self._transact("HELLO")
            except _NoAcknowledgement as exc:
                if time.monotonic() < deadline:
                    continue
                raise CommunicationError(
                    f"nothing answered HELLO within {self.boot_s:g} s at {self.baud} baud (is "
                    f"hardware/firmware/vf_friction flashed, and is this its port?); last: {exc.detail}",
                    device=DEVICE,
                    port=self.port,
                ) from None

    def _next_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) % SEQ_MODULO
        return seq

    def _transact(self, command: str, args: str = "") -> Reply:
        """Send ``command`` with a new sequence number until its reply comes (PROTOCOL.md's table)."""
        if self._serial is None:
            raise CommunicationError("the link is not open (call open() first)", device=DEVICE, port=self.port)
        seq = self._next_seq()
        body = f"{command} {seq} {args}".rstrip()
        line = frame(body)
        counts = self._counts
        last = "no reply"
        for attempt in range(self.retries + 1):
            if attempt:
                counts["retries"] += 1
            self._write(line)
            counts["packets_sent"] += 1
            deadline = time.monotonic() + self.timeout_s
            while True:
                raw = self._read_line(deadline)
                if raw is None:
                    counts["timeouts"] += 1
                    last = f"no reply within {self.timeout_s * 1000:.0f} ms"
                    break
                if not raw.strip(b"\r"):
                    continue
                counts["packets_received"] += 1
                reply = parse_reply(raw)
                if reply is None:
                    counts["corrupted"] += 1
                    last = f"a damaged reply {bytes(raw)!r}"
                    break
                if reply.seq is None:
                    counts["refused"] += 1
                    last = f"NAK {' '.join(reply.what)}"
                    if reply.what and reply.what[0] in _RETRANSMIT_ERRORS:
                        break
                    self._protocol_error(body, reply)
                if reply.seq != seq:
                    counts["stale"] += 1
                    log.debug("%s on %s: stale reply %r while waiting for %d", DEVICE, self.port, raw, seq)
                    continue
                if reply.ok:
                    if reply.what[:1] != (command,):
                        self._protocol_error(body, reply)
                    return reply
                counts["refused"] += 1
                error = reply.what[0] if reply.what else ""
                if error in _RETRANSMIT_ERRORS:
                    last = f"NAK {error}"
                    break
                if error in _REFUSALS and command == "SET":
                    return reply
                self._protocol_error(body, reply)
        raise _NoAcknowledgement(
            f"no acknowledgement of {body!r} after {self.retries + 1} attempts of {self.timeout_s * 1000:.0f} ms "
            f"(last: {last})",
            device=DEVICE,
            port=self.port,
        )

    def _protocol_error(self, body: str, reply: Reply) -> None:
        raise CommunicationError(
            f"expected an acknowledgement of {body!r}, found {'ACK' if reply.ok else 'NAK'} "
            f"{' '.join(reply.what)}: the device speaks another protocol than hardware/firmware/PROTOCOL.md "
            f"version {PROTOCOL_VERSION}",
            device=DEVICE,
            port=self.port,
        )

    def _write(self, line: bytes) -> None:
        try:
            self._serial.write(line)
        except Exception as exc:  # serial.SerialException, OSError: the port failed or vanished
            raise CommunicationError(f"writing failed (the port vanished?): {exc}", device=DEVICE,
                                     port=self.port) from None

    def _read_line(self, deadline: float) -> bytes | None:
        """The next complete line (without LF), or None at the wall-time ``deadline``."""
        buffer = self._buffer
        while True:
            end = buffer.find(b"\n")
            if end >= 0:
                line = bytes(buffer[:end])
                del buffer[:end + 1]
                return line
            if time.monotonic() >= deadline:
                return None
            try:
                chunk = self._serial.read(self._serial.in_waiting or 1)
            except Exception as exc:  # serial.SerialException, OSError
                raise CommunicationError(f"reading failed (the port vanished?): {exc}", device=DEVICE,
                                         port=self.port) from None
            buffer += chunk
