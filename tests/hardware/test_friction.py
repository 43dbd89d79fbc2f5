"""The friction-servo link: PROTOCOL.md's examples, the emulator, the firmware's logic, and FrictionLink over a pty.

Every session of ``hardware/firmware/PROTOCOL.md`` is replayed byte for byte against the
emulator and, where a C++ compiler is installed, against ``vf_friction.ino`` itself
compiled for the host with a stand-in for the Arduino API (tests/hardware/firmware_host).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

serial = pytest.importorskip("serial")

from vfopt.errors import CommunicationError, ConfigError  # noqa: E402
from vfopt.hardware.emulator.friction import FrictionServoEmulator  # noqa: E402
from vfopt.hardware.emulator.pty import LinkFaults, PtyServer  # noqa: E402
from vfopt.hardware.friction import FrictionLink, LinkStats, checksum, frame, parse_reply  # noqa: E402
from vfopt.model.state import Friction  # noqa: E402

H, L = Friction.HIGH, Friction.LOW
ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "hardware" / "firmware"
SKETCH = FIRMWARE / "vf_friction" / "vf_friction.ino"
HOST_STUBS = Path(__file__).resolve().parent / "firmware_host"


class FakeClock:
    """A clock that moves only when slept on."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(0.0, seconds)


# -- PROTOCOL.md's examples -------------------------------------------------------------

Step = tuple[str, str]  # ("send", line) | ("reply", line) | ("wait", seconds)


def sessions() -> list[list[Step]]:
    """The ```session blocks of PROTOCOL.md, each a list of steps."""
    text = (FIRMWARE / "PROTOCOL.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```session\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL)
    out = []
    for block in blocks:
        steps: list[Step] = []
        for line in block.splitlines():
            if line.startswith(">"):
                steps.append(("send", line[2:]))
            elif line.startswith("<"):
                steps.append(("reply", line[2:]))
            elif line.startswith("~"):
                steps.append(("wait", line.split()[1]))
            else:
                raise AssertionError(f"PROTOCOL.md: an example line that is not >, < or ~: {line!r}")
        out.append(steps)
    return out


SESSIONS = sessions()


def expected_replies(steps: list[Step]) -> str:
    return "".join(line + "\n" for kind, line in steps if kind == "reply")


def replay_on_emulator(steps: list[Step]) -> tuple[str, FrictionServoEmulator]:
    clock = FakeClock()
    device = FrictionServoEmulator(clock=clock)
    out = []
    for kind, value in steps:
        if kind == "send":
            out += [r.decode("ascii") for r in device.feed((value + "\n").encode("latin-1"), 115200)]
        elif kind == "wait":
            clock.sleep(float(value))
    return "".join(out), device


def test_protocol_md_has_examples_of_every_command_and_error() -> None:
    assert len(SESSIONS) >= 4
    text = "\n".join(line for steps in SESSIONS for _, line in steps)
    for word in ("HELLO", "QUERY", "SET", "checksum", "too_long", "syntax", "unknown", "low_low", "swap"):
        assert word in text, word
    assert any(kind == "wait" for steps in SESSIONS for kind, _ in steps)


@pytest.mark.parametrize("index", range(len(SESSIONS)))
def test_the_emulator_answers_every_protocol_example_byte_for_byte(index: int) -> None:
    steps = SESSIONS[index]
    got, _ = replay_on_emulator(steps)
    assert got == expected_replies(steps)


def test_the_host_writes_the_examples_lines_and_reads_their_replies() -> None:
    sent = [line for steps in SESSIONS for kind, line in steps if kind == "send"]
    replies = [line for steps in SESSIONS for kind, line in steps if kind == "reply"]
    well_formed = [line for line in sent if re.fullmatch(r"(HELLO|QUERY) \d+\*[0-9A-F]{2}|SET \d+ left=(high|low) "
                                                         r"right=(high|low)\*[0-9A-F]{2}", line)]
    assert len(well_formed) >= 10
    for line in well_formed:
        body = line[: line.rindex("*")]
        if checksum(body.encode()) == line[-2:]:
            assert frame(body) == (line + "\n").encode()
    assert frame("QUERY 10") != b"QUERY 10*00\n"  # the example's deliberately damaged line
    for line in replies:
        reply = parse_reply(line.encode())
        assert reply is not None, line
        assert reply.ok == line.startswith("ACK")
    assert parse_reply(b"ACK 1 QUERY left=high right=high*48") is None  # one bit off in the checksum


def test_the_emulator_keeps_partial_lines_ignores_cr_and_wrong_baud_rates() -> None:
    calls: list[tuple[Friction, Friction]] = []
    device = FrictionServoEmulator(lambda left, right: calls.append((left, right)))
    line = frame("SET 3 left=high right=low")
    assert device.feed(line[:7], 115200) == []
    assert device.feed(line[7:-1] + b"\r\n", 115200) == [frame("ACK 3 SET left=high right=low")]
    assert calls == [(H, L)] and device.commanded == (H, L)
    assert device.feed(frame("QUERY 4"), 57600) == []  # noise at another rate
    assert device.feed(frame("QUERY 4") + frame("QUERY 5"), None) == [
        frame("ACK 4 QUERY left=high right=low"), frame("ACK 5 QUERY left=high right=low")]
    assert device.feed(b"QUERY 6\x00*" + checksum(b"QUERY 6\x00").encode() + b"\n", 115200) == [
        frame("NAK - checksum left=high right=low")]
    mute = FrictionServoEmulator(lambda left, right: calls.append((left, right)), never_ack=True)
    assert mute.feed(frame("SET 1 left=high right=low"), 115200) == []
    assert mute.commanded == (H, H) and mute.lines_received == 1 and len(calls) == 1


def test_the_watchdog_puts_both_surfaces_high_and_tells_the_plant() -> None:
    clock = FakeClock()
    calls: list[tuple[Friction, Friction]] = []
    device = FrictionServoEmulator(lambda left, right: calls.append((left, right)), clock=clock)
    device.feed(frame("SET 0 left=low right=high"), 115200)
    clock.sleep(1.0)
    device.poll()
    assert device.commanded == (L, H)  # exactly the watchdog time: not yet
    clock.sleep(0.01)
    device.poll()
    assert device.commanded == (H, H) and calls == [(L, H), (H, H)] and device.watchdog_trips == 1
    clock.sleep(5.0)
    device.poll()
    assert device.watchdog_trips == 1  # both high: nothing to do
    off = FrictionServoEmulator(clock=clock, watchdog_s=0.0)
    off.feed(frame("SET 0 left=low right=high"), 115200)
    clock.sleep(100.0)
    off.poll()
    assert off.commanded == (L, H)


# -- the firmware itself, compiled for the host ----------------------------------------


@pytest.fixture(scope="module")
def firmware_binary(tmp_path_factory: pytest.TempPathFactory) -> Path:
    compiler = shutil.which("g++") or shutil.which("clang++")
    if compiler is None:
        pytest.skip("no C++ compiler to build the sketch for the host")
    out = tmp_path_factory.mktemp("firmware") / "vf_friction"
    subprocess.run(
        [compiler, "-std=c++17", "-Wall", "-Wextra", "-Werror", "-I", str(HOST_STUBS), "-I", str(SKETCH.parent),
         str(HOST_STUBS / "harness.cpp"), "-o", str(out)],
        check=True, capture_output=True, timeout=120,
    )
    return out


def run_firmware(binary: Path, steps: list[Step]) -> tuple[str, str]:
    script = "".join(
        (f"> {value}\n" if value else ">\n") if kind == "send" else f"~ {value} s\n"
        for kind, value in steps if kind != "reply"
    )
    done = subprocess.run([str(binary)], input=script.encode("latin-1"), capture_output=True, timeout=20, check=True)
    return done.stdout.decode("latin-1"), done.stderr.decode("ascii")


@pytest.mark.parametrize("index", range(len(SESSIONS)))
def test_the_sketch_answers_every_protocol_example_byte_for_byte(firmware_binary: Path, index: int) -> None:
    steps = SESSIONS[index]
    got, _ = run_firmware(firmware_binary, steps)
    assert got == expected_replies(steps)


def test_the_sketch_holds_both_surfaces_high_from_its_first_pulse(firmware_binary: Path) -> None:
    source = SKETCH.read_text(encoding="utf-8")

    def constant(name: str) -> int:
        match = re.search(rf"const uint8_t {name} = (\d+);", source)
        assert match, name
        return int(match[1])

    _, log = run_firmware(firmware_binary, [("send", "QUERY 1*" + checksum(b"QUERY 1"))])
    calls = log.splitlines()
    for servo, pin, high in (("servo0", "LEFT_PIN", "LEFT_HIGH_DEG"), ("servo1", "RIGHT_PIN", "RIGHT_HIGH_DEG")):
        mine = [c.split(" ", 1)[1] for c in calls if c.startswith(servo + " ")]
        attach = mine.index(f"attach {constant(pin)}")
        assert attach > 0 and mine[:attach] == [f"write {constant(high)}"]  # written before attach, and high
        assert all(c == f"write {constant(high)}" for c in mine[attach + 1:])
    assert (constant("LEFT_PIN"), constant("RIGHT_PIN")) == (9, 10)


# -- FrictionLink over a real pseudo-terminal ------------------------------------------


class Scripted:
    """A device between the emulator and the pty: logs the host's lines and spoils chosen replies.

    ``spoil`` maps a reply's index (0, 1, ...) to a function from the reply to what is sent instead.
    """

    def __init__(self, device: FrictionServoEmulator, spoil: dict[int, Callable[[bytes], list[bytes]]] | None = None):
        self.device = device
        self.spoil = spoil or {}
        self.lines: list[bytes] = []
        self.replies = 0
        self._partial = b""

    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        self._partial += data
        *complete, self._partial = self._partial.split(b"\n")
        self.lines += complete
        out: list[bytes] = []
        for reply in self.device.feed(data, baud):
            n, self.replies = self.replies, self.replies + 1
            out += self.spoil[n](reply) if n in self.spoil else [reply]
        return out


def drop(reply: bytes) -> list[bytes]:
    return []


def corrupt(reply: bytes) -> list[bytes]:
    return [reply[:4] + bytes([reply[4] ^ 0x01]) + reply[5:]]


def stale_first(reply: bytes) -> list[bytes]:
    return [frame("ACK 977 QUERY left=low right=high"), reply]


def serve(device: object, faults: LinkFaults | None = None, seed: int = 0) -> PtyServer:
    return PtyServer(device, faults, seed=seed, name="friction servos")  # type: ignore[arg-type]


def test_a_link_greets_sets_queries_with_sequence_numbers_and_names_both_fingers() -> None:
    calls: list[tuple[Friction, Friction]] = []
    device = Scripted(FrictionServoEmulator(lambda left, right: calls.append((left, right))))
    clock = FakeClock()
    with serve(device) as server, FrictionLink(server.port, clock=clock) as link:
        assert link.info is not None and (link.info.name, link.info.version, link.info.watchdog_ms) == (
            "vf_friction", 1, 1000)
        assert link.in_force() == (H, H) and link.commanded == (H, H)
        link.set(H, L)
        link.set(H, H)
        clock.sleep(0.5)
        link.set(L, H)
        assert link.query() == (L, H)
        assert link.stats == LinkStats(packets_sent=5, packets_received=5)
    assert device.lines == [
        b"HELLO 0*52",
        b"SET 1 left=high right=low*52",
        b"SET 2 left=high right=high*2B",
        b"SET 3 left=low right=high*50",
        b"QUERY 4*5E",
    ]
    assert calls == [(H, L), (H, H), (L, H)]
    assert not link.is_open


def test_a_dropped_or_corrupted_reply_is_retransmitted_with_the_same_sequence_number() -> None:
    device = Scripted(FrictionServoEmulator(), {1: drop, 3: corrupt})
    with serve(device) as server, FrictionLink(server.port, timeout_s=0.1) as link:
        link.set(H, L)  # reply 1 dropped: a timeout, then the retransmission's reply (2)
        assert link.query() == (H, L)  # reply 3 corrupted: retransmitted at once, reply 4
        stats = link.stats
    assert device.lines[1:] == [b"SET 1 left=high right=low*52"] * 2 + [b"QUERY 2*58"] * 2
    assert (stats.retries, stats.timeouts, stats.corrupted, stats.stale) == (2, 1, 1, 0)
    assert device.device.sets_applied == 2  # a retransmitted SET is harmless


def test_a_stale_reply_is_ignored() -> None:
    device = Scripted(FrictionServoEmulator(), {1: stale_first})
    with serve(device) as server, FrictionLink(server.port) as link:
        assert link.query() == (H, H)  # not the stale line's left=low right=high
        assert link.commanded == (H, H)
        assert (link.stats.stale, link.stats.retries) == (1, 0)


def test_a_late_reply_completes_its_command_and_its_duplicate_is_stale_later() -> None:
    faults = LinkFaults(late_rate=1.0, late_s=0.3)
    with serve(FrictionServoEmulator(), faults) as server, FrictionLink(server.port, timeout_s=0.2, boot_s=2.0) as link:
        time.sleep(0.7)  # the duplicate answer to HELLO's retransmission arrives meanwhile
        link.set(H, L)
        stats = link.stats
        assert link.commanded == (H, L)
    assert stats.timeouts >= 2 and stats.retries >= 2 and stats.stale >= 1


def test_no_acknowledgement_ends_in_a_communication_error_naming_the_port_after_bounded_retries() -> None:
    emulator = FrictionServoEmulator()
    with serve(emulator) as server, FrictionLink(server.port, timeout_s=0.05, retries=2) as link:
        emulator.never_ack = True
        start = time.monotonic()
        with pytest.raises(CommunicationError) as info:
            link.set(H, L)
        elapsed = time.monotonic() - start
        assert link.stats.packets_sent == 1 + 3 and link.stats.timeouts == 3
        assert link.commanded == (H, H) and link.in_force() == (H, H) and emulator.commanded == (H, H)
    message = str(info.value)
    assert message.startswith(f"friction servos on {server.port}: no acknowledgement of 'SET 1 left=high right=low' "
                              "after 3 attempts of 50 ms")
    assert info.value.port == server.port and info.value.device == "friction servos"
    assert 0.15 <= elapsed < 1.0


def test_opening_fails_in_one_line_naming_the_port() -> None:
    with pytest.raises(CommunicationError, match=r"^friction servos on /dev/vf-hand-nowhere: cannot open the port"):
        FrictionLink("/dev/vf-hand-nowhere").open()
    with serve(FrictionServoEmulator(never_ack=True)) as server:
        link = FrictionLink(server.port, timeout_s=0.05, retries=1, boot_s=0.2)
        with pytest.raises(CommunicationError, match=r"nothing answered HELLO within 0.2 s at 115200 baud") as info:
            link.open()
        assert server.port in str(info.value) and "\n" not in str(info.value)
        assert not link.is_open
    # the host at the wrong rate: the device hears noise
    with serve(FrictionServoEmulator(baud=9600)) as server, pytest.raises(CommunicationError,
                                                                          match="nothing answered HELLO"):
        FrictionLink(server.port, timeout_s=0.05, retries=0, boot_s=0.1).open()


class OtherFirmware:
    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        return [frame("ACK 0 HELLO servo_box 2 watchdog_ms=0 left=high right=high")] if data.endswith(b"\n") else []


def test_another_protocol_is_refused_at_open() -> None:
    with serve(OtherFirmware()) as server, pytest.raises(
        CommunicationError, match=r"expected the vf_friction protocol version 1 .*found a device that answers HELLO "
                                  r"with 'HELLO servo_box 2 watchdog_ms=0'"):
        FrictionLink(server.port).open()


def test_both_low_and_a_direct_swap_are_refused_before_anything_is_sent() -> None:
    emulator = FrictionServoEmulator()
    with serve(emulator) as server, FrictionLink(server.port) as link:
        with pytest.raises(ConfigError, match=r"at least one friction surface high, found \{low, low\}"):
            link.set(L, L)
        link.set(H, L)
        with pytest.raises(ConfigError, match=r"through \{high, high\}, found \{high, low\} -> \{low, high\}"):
            link.set(L, H)
        assert link.stats.packets_sent == 2 and emulator.lines_received == 2  # HELLO and the one SET
        assert link.commanded == (H, L)


def test_a_device_refusal_is_a_config_error_and_its_state_is_adopted() -> None:
    clock = FakeClock()
    emulator = FrictionServoEmulator(clock=clock)
    with serve(emulator) as server, FrictionLink(server.port, clock=clock) as link:
        emulator.commanded = (L, H)  # the device differs from the host's record (as after a missed reply)
        with pytest.raises(ConfigError, match=r"refused left=high right=low \(swap\); it commands left=low right=high"):
            link.set(H, L)
        assert link.commanded == (L, H)
        assert link.stats.refused == 1


def test_in_force_follows_the_switch_time_on_the_clock() -> None:
    clock = FakeClock(100.0)
    with serve(FrictionServoEmulator(clock=clock)) as server, FrictionLink(server.port, clock=clock) as link:
        link.set(H, L)
        assert link.complete_at == 100.5
        clock.sleep(0.375)
        assert link.in_force() == (H, H)
        clock.sleep(0.125)
        assert link.in_force() == (H, L)
        link.set(H, H)
        clock.sleep(0.125)
        link.set(L, H)  # lowers a surface while {high, high} is still coming: waits for it first
        assert clock.now() == 101.0
        assert link.in_force() == (H, H) and link.commanded == (L, H)
        clock.sleep(0.5)
        assert link.in_force() == (L, H)
        link.set(H, H)
        clock.sleep(0.25)
        link.set(H, H)  # the same again: no new switch, no wait
        assert clock.now() == 101.75 and link.complete_at == 102.0
        link.wait_in_force()
        assert clock.now() == 102.0 and link.in_force() == (H, H)


def test_a_watchdog_trip_seen_by_query_is_adopted() -> None:
    clock = FakeClock()
    emulator = FrictionServoEmulator(clock=clock)
    with serve(emulator) as server, FrictionLink(server.port, clock=clock) as link:
        link.set(H, L)
        clock.sleep(1.5)  # the host falls silent longer than the device's watchdog
        assert link.query() == (H, H)
        assert link.commanded == (H, H) and link.in_force() == (H, L)  # the servos are on their way back
        clock.sleep(0.5)
        assert link.in_force() == (H, H)


def test_opening_a_device_left_with_a_surface_low_sets_both_high_and_waits() -> None:
    clock = FakeClock()
    emulator = FrictionServoEmulator(clock=clock, watchdog_s=0.0)
    emulator.commanded = (H, L)  # the host restarted while the board kept running
    with serve(emulator) as server, FrictionLink(server.port, clock=clock) as link:
        assert emulator.commanded == (H, H)
        assert link.in_force() == (H, H) and clock.now() == pytest.approx(0.5)


def test_a_vanished_port_is_a_communication_error() -> None:
    with serve(FrictionServoEmulator(), LinkFaults(vanish_after=2)) as server, FrictionLink(
        server.port, timeout_s=0.05, retries=1
    ) as link:
        link.query()
        with pytest.raises(CommunicationError, match=re.escape(f"friction servos on {server.port}: ")):
            link.query()


def test_seeded_link_faults_cost_retries_not_commands() -> None:
    faults = LinkFaults(drop_rate=0.25, corrupt_rate=0.25)
    with serve(FrictionServoEmulator(), faults, seed=11) as server, FrictionLink(
        server.port, timeout_s=0.1, retries=8
    ) as link:
        link.set(H, L)
        for _ in range(15):
            assert link.query() == (H, L)
        stats = link.stats
        counters = server.counters
    assert counters.dropped + counters.corrupted > 0
    assert stats.retries >= counters.dropped + counters.corrupted
    assert stats.timeouts >= counters.dropped and stats.corrupted >= 1
