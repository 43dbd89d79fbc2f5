"""dynamixel-sdk's client (vfopt.hardware.dynamixel.DynamixelBus) against the emulated motors on a real pty.

Every instruction's bytes are compared with the codec's (which the ROBOTIS examples pin,
test_protocol2.py); retries on dropped and corrupted replies, the Bus Watchdog and the
error bits are exercised through the SDK as a real host would meet them.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("serial")

from vfopt.errors import CommunicationError, ConfigError, DeviceFaultError
from vfopt.hardware import dynamixel as dxl
from vfopt.hardware.emulator.dynamixel import DynamixelEmulator, EmulatedMotor
from vfopt.hardware.emulator.pty import PtyServer
from vfopt.hardware.protocol2 import (
    BROADCAST_ID,
    Instruction,
    PacketReader,
    instruction_packet,
    read_params,
    sync_read_params,
    sync_write_params,
    write_params,
)

BAUD = 1_000_000
LATENCY_MS = 100.0  # a timeout of 200 ms: no reply is late by that much, even on a loaded machine
FAULT_LATENCY_MS = 10.0  # where replies are dropped on purpose: each costs 22 ms, not 202


class Recorder:
    """Wraps the emulator: keeps every byte the host sent, and drops or corrupts chosen replies."""

    def __init__(self, device: DynamixelEmulator) -> None:
        self.device = device
        self.received = bytearray()
        self.drop: set[int] = set()
        self.corrupt: set[int] = set()
        self.replies = 0

    def feed(self, data: bytes, baud: int | None) -> Sequence[bytes]:
        self.received += data
        out = []
        for reply in self.device.feed(data, baud):
            n = self.replies
            self.replies += 1
            if n in self.drop:
                continue
            if n in self.corrupt:
                reply = reply[:-3] + bytes([reply[-3] ^ 0x5A]) + reply[-2:]
            out.append(reply)
        return out

    def take(self) -> bytes:
        data = bytes(self.received)
        self.received.clear()
        return data


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(params=[LATENCY_MS])
def rig(request: pytest.FixtureRequest) -> Iterator[tuple[DynamixelEmulator, Recorder, PtyServer, dxl.DynamixelBus,
                                                         Clock]]:
    clock = Clock()
    emulator = DynamixelEmulator([EmulatedMotor(1, baud=BAUD), EmulatedMotor(2, baud=BAUD)], clock=clock)
    recorder = Recorder(emulator)
    with PtyServer(recorder, name="motors") as server:
        bus = dxl.DynamixelBus(server.port, BAUD, latency_ms=request.param, names={1: "left motor", 2: "right motor"})
        with bus:
            yield emulator, recorder, server, bus, clock


faulty = pytest.mark.parametrize("rig", [FAULT_LATENCY_MS], indirect=True)


def sent(recorder: Recorder, server: PtyServer) -> bytes:
    assert server.sync()
    return recorder.take()


def test_every_instruction_crosses_the_bus_as_the_protocol_says(rig) -> None:  # type: ignore[no-untyped-def]
    emulator, recorder, server, bus, _ = rig
    info = bus.ping(1)
    assert (info.model_number, info.firmware_version, info.model) == (1020, 48, "XM430-W350")
    assert sent(recorder, server) == (instruction_packet(1, Instruction.PING)
                                      + instruction_packet(1, Instruction.READ, read_params(6, 1)))
    bus.write(2, dxl.OPERATING_MODE, 5)
    assert sent(recorder, server) == instruction_packet(2, Instruction.WRITE, write_params(11, b"\x05"))
    assert emulator.motor(2).get(dxl.OPERATING_MODE) == 5
    bus.configure_indirect(1)
    bus.configure_indirect(2)
    assert sent(recorder, server) == b"".join(
        instruction_packet(i, Instruction.WRITE, write_params(168, dxl.indirect_table())) for i in (1, 2))
    bus.ping(2)
    recorder.take()
    emulator.motor(1).set(dxl.PRESENT_POSITION, 2100)
    emulator.motor(2).set(dxl.PRESENT_POSITION, -5)
    emulator.motor(2).set(dxl.PRESENT_VELOCITY, -12)
    states = bus.sync_read_state([1, 2])
    assert sent(recorder, server) == instruction_packet(BROADCAST_ID, Instruction.FAST_SYNC_READ,
                                                        sync_read_params(224, 14, [1, 2]))
    assert (states[1].position_ticks, states[2].position_ticks, states[2].velocity_units) == (2100, -5, -12)
    goals = {1: dxl.Goal(2000, 178, 60), 2: dxl.Goal(-7, 119, 1)}
    bus.sync_write_goals(goals)
    assert sent(recorder, server) == instruction_packet(BROADCAST_ID, Instruction.SYNC_WRITE, sync_write_params(
        238, 10, {i: g.encode() for i, g in goals.items()}))
    for ident, goal in goals.items():  # through the indirect addresses, onto the goal registers
        motor = emulator.motor(ident)
        assert (motor.get(dxl.GOAL_POSITION), motor.get(dxl.GOAL_CURRENT), motor.get(dxl.PROFILE_VELOCITY)) == (
            goal.position_ticks, goal.current_units, goal.profile_velocity_units)
    bus.reboot(1)
    assert sent(recorder, server) == instruction_packet(1, Instruction.REBOOT)
    stats = bus.stats
    assert (stats.retries, stats.timeouts, stats.corrupt) == (0, 0, 0)
    assert stats.instruction_packets == 10 and stats.status_packets == 9  # the sync write has no answer


def test_plain_sync_read_for_firmware_before_fast_sync_read(rig) -> None:  # type: ignore[no-untyped-def]
    emulator, recorder, server, bus, _ = rig
    for ident in (1, 2):
        emulator.motor(ident).set(dxl.FIRMWARE_VERSION, 44)
        bus.ping(ident)
        bus.configure_indirect(ident)
    recorder.take()
    assert not bus.uses_fast_read([1, 2])
    before = bus.stats.status_packets
    bus.sync_read_state([2, 1])
    assert sent(recorder, server) == instruction_packet(BROADCAST_ID, Instruction.SYNC_READ,
                                                        sync_read_params(224, 14, [2, 1]))
    assert bus.stats.status_packets == before + 2  # one status packet per motor


@faulty
def test_a_dropped_or_corrupted_reply_is_retried_and_counted(rig) -> None:  # type: ignore[no-untyped-def]
    emulator, recorder, server, bus, _ = rig
    for ident in (1, 2):
        bus.ping(ident)
        bus.configure_indirect(ident)
    emulator.motor(1).set(dxl.PRESENT_POSITION, 1234)
    recorder.take()
    recorder.drop = {recorder.replies}
    assert bus.sync_read_state([1, 2])[1].position_ticks == 1234
    recorder.corrupt = {recorder.replies}
    assert bus.read(1, dxl.PRESENT_POSITION) == 1234
    stats = bus.stats
    assert stats.timeouts >= 1 and stats.corrupt >= 1 and stats.failures == 0
    assert stats.retries == stats.timeouts + stats.corrupt  # every failed try was tried again
    reader = PacketReader()
    packets = reader.feed(sent(recorder, server))
    kinds = [p.instruction for p in packets]
    assert kinds.count(Instruction.FAST_SYNC_READ) >= 2 and kinds.count(Instruction.READ) >= 2


@faulty
def test_bounded_retries_end_in_a_communication_error_naming_device_and_port(rig) -> None:  # type: ignore
    _, recorder, server, bus, _ = rig
    recorder.drop = set(range(recorder.replies, recorder.replies + 10))
    with pytest.raises(CommunicationError, match=r"left motor on /dev/pts/\d+: read of Present Position .*"
                                                 r"no status packet arrived .*\(4 tries\)") as caught:
        bus.read(1, dxl.PRESENT_POSITION)
    assert caught.value.port == server.port and caught.value.device == "left motor"
    assert bus.stats.timeouts == 4 and bus.stats.retries == 3 and bus.stats.failures == 1


def test_eeprom_is_written_only_with_torque_off(rig) -> None:  # type: ignore[no-untyped-def]
    emulator, _, _, bus, _ = rig
    bus.write(1, dxl.TORQUE_ENABLE, 1)
    with pytest.raises(DeviceFaultError, match=r"left motor: write of Operating Mode .* refused: access error"):
        bus.write(1, dxl.OPERATING_MODE, 5)
    assert emulator.motor(1).get(dxl.OPERATING_MODE) == 3
    bus.write(1, dxl.TORQUE_ENABLE, 0)
    bus.write(1, dxl.OPERATING_MODE, 5)
    assert bus.read(1, dxl.OPERATING_MODE) == 5


def test_device_rules_give_the_documented_error_numbers() -> None:
    motor = EmulatedMotor(1)
    assert motor.write(dxl.GOAL_POSITION.address, b"\x00\x01") == 5  # data length: half a register
    assert motor.write(dxl.PRESENT_POSITION.address, bytes(4)) == 7  # access: read-only
    assert motor.write(dxl.GOAL_CURRENT.address, (1194).to_bytes(2, "little")) == 4  # range
    motor.set(dxl.CURRENT_LIMIT, 500)
    assert motor.write(dxl.GOAL_CURRENT.address, (501).to_bytes(2, "little")) == 6  # limit
    assert motor.write(dxl.GOAL_CURRENT.address, (500).to_bytes(2, "little")) == 0
    assert motor.read(250, 4)[0] == 7  # beyond the emulated table


def test_the_bus_watchdog_stops_a_motor_whose_host_fell_silent(rig) -> None:  # type: ignore[no-untyped-def]
    emulator, _, _, bus, clock = rig
    for ident in (1, 2):
        bus.configure_indirect(ident)
    motor = emulator.motor(1)
    motor.set(dxl.PRESENT_POSITION, 1500)
    bus.sync_write_goals({1: dxl.Goal(2500, 100, 50)})
    bus.write(1, dxl.TORQUE_ENABLE, 1)
    bus.write(1, dxl.BUS_WATCHDOG, 5)  # 100 ms
    clock.t = 0.09
    assert emulator.tick(clock.t) == []
    bus.sync_read_state([1, 2])  # a packet: the interval starts again
    clock.t = 0.18
    assert emulator.tick(clock.t) == []
    clock.t = 0.30
    assert emulator.tick(clock.t) == [1]
    assert motor.get(dxl.GOAL_POSITION) == 1500  # stopped where it was
    state = bus.sync_read_state([1, 2])[1]
    assert state.watchdog_tripped and state.torque
    with pytest.raises(DeviceFaultError, match="data range error"):
        bus.write(1, dxl.GOAL_POSITION, 2000)
    bus.write(1, dxl.BUS_WATCHDOG, 0)  # clears the error
    bus.write(1, dxl.GOAL_POSITION, 2000)
    assert motor.get(dxl.GOAL_POSITION) == 2000


def test_a_hardware_error_sets_the_alert_bit_turns_torque_off_and_needs_a_reboot(rig) -> None:  # type: ignore
    emulator, _, _, bus, _ = rig
    bus.configure_indirect(2)
    bus.write(2, dxl.TORQUE_ENABLE, 1)
    emulator.motor(2).set_hardware_error(dxl.HardwareError.OVERLOAD)
    state = bus.sync_read_state([2])[2]
    assert state.hardware_error == dxl.HardwareError.OVERLOAD and not state.torque
    assert state.errors == ("overload (a persistent load above the maximum output)",)
    with pytest.raises(DeviceFaultError, match="result fail"):
        bus.write(2, dxl.TORQUE_ENABLE, 1)
    bus.reboot(2)
    assert bus.read(2, dxl.HARDWARE_ERROR_STATUS) == 0
    bus.write(2, dxl.TORQUE_ENABLE, 1)
    assert emulator.motor(2).torque


def test_every_result_code_and_error_bit_has_words() -> None:
    sdk = pytest.importorskip("dynamixel_sdk")
    for result in dxl.Result:
        assert getattr(sdk, f"COMM_{result.name}") == result.value and result.words
    assert "unknown result code" in dxl.result_words(-1)
    every = sum(dxl.HardwareError)
    assert len(dxl.hardware_error_words(every)) == len(dxl.HardwareError)
    assert dxl.hardware_error_words(0x40) == ("unknown bits 0x40",)


def test_a_scan_finds_each_motor_at_its_baud_rate_only() -> None:
    emulator = DynamixelEmulator([EmulatedMotor(20, baud=57600), EmulatedMotor(21, baud=1_000_000)])
    with PtyServer(emulator, name="motors") as server, dxl.DynamixelBus(server.port, BAUD) as bus:
        found = bus.scan(bauds=(57600, 1_000_000))
        assert [(m.ident, m.baud, m.model) for m in found] == [(20, 57600, "XM430-W350"), (21, 1_000_000, "XM430-W350")]
        assert bus.ping(21).baud == BAUD  # the port is back at its own rate


def test_a_vanished_port_fails_at_once(rig) -> None:  # type: ignore[no-untyped-def]
    _, _, server, bus, _ = rig
    server.vanish()
    with pytest.raises(CommunicationError, match="the port failed"):
        bus.read(1, dxl.PRESENT_POSITION)


def test_opening_a_missing_port_names_it() -> None:
    with pytest.raises(CommunicationError, match="motor bus on /dev/nonexistent-vf: cannot open the port"):
        dxl.DynamixelBus("/dev/nonexistent-vf", BAUD).open()


def test_values_that_would_need_byte_stuffing_are_refused() -> None:
    with pytest.raises(ConfigError, match="holds FF FF FD"):
        dxl.check_unstuffed(dxl.Goal(-131073, 100, 10).encode(), "goal")
    dxl.check_unstuffed(dxl.Goal(2048, 100, 10).encode(), "goal")
    with pytest.raises(ConfigError, match="Goal Current"):
        dxl.Goal(0, 5000, 1).encode()
