"""The Protocol 2.0 codec against the byte-exact packets of ROBOTIS's documentation, both directions.

The packets are the examples of the e-Manual's Protocol 2.0 page (emanual.robotis.com,
docs/en/dxl/protocol2): each instruction is built from its meaning and compared with the
documented bytes, and each documented status packet is decoded and its meaning checked.
"""

from __future__ import annotations

import pytest

from vfopt.hardware.protocol2 import (
    ALERT_BIT,
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketError,
    PacketReader,
    ProtocolError,
    crc16,
    decode,
    describe_error,
    encode,
    fast_sync_read_status,
    instruction_packet,
    parse_fast_sync_read,
    parse_sync_write,
    read_params,
    status_packet,
    stuff,
    sync_read_params,
    sync_write_params,
    unstuff,
    write_params,
)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# (name, instruction bytes, built from, [(status bytes, id, error, data)])
PING_1 = h("FF FF FD 00 01 03 00 01 19 4E")
PING_1_STATUS = h("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
PING_BROADCAST = h("FF FF FD 00 FE 03 00 01 31 42")
PING_2_STATUS = h("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D")
READ = h("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
READ_STATUS = h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
WRITE = h("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")
EMPTY_STATUS = h("FF FF FD 00 01 04 00 55 00 A1 0C")
REBOOT = h("FF FF FD 00 01 03 00 08 2F 4E")
ACTION = h("FF FF FD 00 01 03 00 05 02 CE")
SYNC_READ = h("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")
SYNC_READ_STATUS_2 = h("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE")
SYNC_WRITE = h("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
FAST_SYNC_READ = h("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2")
FAST_SYNC_READ_STATUS = h(
    "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E"
)


def test_instruction_packets_are_built_byte_for_byte_as_documented() -> None:
    assert instruction_packet(1, Instruction.PING) == PING_1
    assert instruction_packet(BROADCAST_ID, Instruction.PING) == PING_BROADCAST
    assert instruction_packet(1, Instruction.READ, read_params(132, 4)) == READ
    assert instruction_packet(1, Instruction.WRITE, write_params(116, (512).to_bytes(4, "little"))) == WRITE
    assert instruction_packet(1, Instruction.REBOOT) == REBOOT
    assert instruction_packet(1, Instruction.ACTION) == ACTION
    assert instruction_packet(BROADCAST_ID, Instruction.SYNC_READ, sync_read_params(132, 4, [1, 2])) == SYNC_READ
    data = {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")}
    assert instruction_packet(BROADCAST_ID, Instruction.SYNC_WRITE, sync_write_params(116, 4, data)) == SYNC_WRITE
    params = sync_read_params(132, 4, [3, 7, 4])
    assert instruction_packet(BROADCAST_ID, Instruction.FAST_SYNC_READ, params) == FAST_SYNC_READ


def test_status_packets_are_built_byte_for_byte_as_documented() -> None:
    assert status_packet(1, 0, h("06 04 26")) == PING_1_STATUS
    assert status_packet(2, 0, h("06 04 26")) == PING_2_STATUS
    assert status_packet(1, 0, (166).to_bytes(4, "little")) == READ_STATUS
    assert status_packet(2, 0, (2079).to_bytes(4, "little")) == SYNC_READ_STATUS_2
    assert status_packet(1) == EMPTY_STATUS
    replies = [(3, 0, (166).to_bytes(4, "little")), (7, 0, (2079).to_bytes(4, "little")),
               (4, 0, (1023).to_bytes(4, "little"))]
    assert fast_sync_read_status(replies) == FAST_SYNC_READ_STATUS


def test_documented_status_packets_decode_to_their_meaning() -> None:
    ping = decode(PING_1_STATUS)
    assert (ping.ident, ping.is_status, ping.error) == (1, True, 0)
    assert int.from_bytes(ping.data[:2], "little") == 1030  # XM430-W210
    assert ping.data[2] == 38  # firmware
    read = decode(READ_STATUS)
    assert int.from_bytes(read.data, "little") == 166
    assert decode(EMPTY_STATUS) == Packet(1, Instruction.STATUS, b"\x00")
    fast = decode(FAST_SYNC_READ_STATUS)
    assert parse_fast_sync_read(fast, 4) == [
        (3, 0, (166).to_bytes(4, "little")), (7, 0, (2079).to_bytes(4, "little")),
        (4, 0, (1023).to_bytes(4, "little")),
    ]


def test_documented_instruction_packets_decode_to_their_meaning() -> None:
    write = decode(WRITE)
    assert (write.ident, write.instruction) == (1, Instruction.WRITE)
    assert write.params == write_params(116, (512).to_bytes(4, "little"))
    sync = decode(SYNC_WRITE)
    assert sync.ident == BROADCAST_ID
    address, length, data = parse_sync_write(sync.params)
    assert (address, length) == (116, 4)
    assert {k: int.from_bytes(v, "little") for k, v in data.items()} == {1: 150, 2: 170}
    assert decode(FAST_SYNC_READ).params == sync_read_params(132, 4, [3, 7, 4])


def test_crc_is_the_documented_one() -> None:
    assert crc16(PING_1[:-2]) == 0x4E19
    assert crc16(SYNC_WRITE[:-2]) == 0x8782


def test_a_bad_crc_or_length_is_refused_with_what_was_found() -> None:
    bad = bytearray(READ_STATUS)
    bad[9] ^= 0x01
    with pytest.raises(ProtocolError, match="CRC mismatch"):
        decode(bytes(bad))
    with pytest.raises(ProtocolError, match="expected 15 bytes"):
        decode(READ_STATUS[:-1] + b"\x00\x00")
    with pytest.raises(ProtocolError, match="starting FF FF FD 00"):
        decode(b"\x00" + READ_STATUS[1:])


def test_byte_stuffing_inserts_and_removes_an_fd_after_every_header_pattern() -> None:
    body = h("03 10 00 FF FF FD 00 FF FF FD")
    stuffed = stuff(body)
    assert stuffed == h("03 10 00 FF FF FD FD 00 FF FF FD FD")
    assert unstuff(stuffed) == body
    packet = encode(1, Instruction.WRITE, h("10 00 FF FF FD 00"))
    assert packet[5] == 10  # LEN counts the stuffed byte
    assert decode(packet).params == h("10 00 FF FF FD 00")


class _CapturePort:
    """Enough of dynamixel-sdk's PortHandler to capture what its packet handler writes."""

    is_using = False
    written = b""

    def clearPort(self) -> None: ...

    def writePort(self, packet: list[int]) -> int:
        self.written = bytes(packet)
        return len(packet)


def test_packets_without_a_header_pattern_match_dynamixel_sdk() -> None:
    sdk = pytest.importorskip("dynamixel_sdk")
    handler = sdk.PacketHandler(2.0)
    for data in (h("12 34 56 78"), h("FF FF 00 FD"), h("FD FF FF 00")):
        port = _CapturePort()
        handler.writeTxOnly(port, 1, 0x0074, len(data), list(data))
        assert port.written == encode(1, Instruction.WRITE, write_params(0x0074, data)), data.hex(" ")


def test_dynamixel_sdk_sends_a_header_pattern_unstuffed() -> None:
    """dynamixel-sdk 4.1.0's addStuffing builds the stuffed packet in a new list and drops it.

    So the driver refuses to send data holding FF FF FD (vfopt.hardware.dynamixel); if
    this test starts failing, the SDK stuffs again and the guard may go.
    """
    sdk = pytest.importorskip("dynamixel_sdk")
    port = _CapturePort()
    sdk.PacketHandler(2.0).writeTxOnly(port, 1, 0x0074, 4, [0xFF, 0xFF, 0xFD, 0x00])
    assert port.written[:14] == h("FF FF FD 00 01 09 00 03 74 00 FF FF FD 00")
    assert port.written != encode(1, Instruction.WRITE, write_params(0x0074, h("FF FF FD 00")))


def test_a_reader_splits_a_stream_keeps_partial_packets_and_skips_garbage() -> None:
    reader = PacketReader()
    stream = b"\x00\x12" + PING_1 + SYNC_WRITE + READ
    got: list[Packet] = []
    for i in range(0, len(stream), 5):
        got += reader.feed(stream[i: i + 5])
    assert [p.instruction for p in got] == [Instruction.PING, Instruction.SYNC_WRITE, Instruction.READ]
    assert reader.skipped == 2
    corrupt = bytearray(PING_1)
    corrupt[-1] ^= 0xFF
    assert reader.feed(bytes(corrupt) + WRITE) == [decode(WRITE)]
    assert reader.bad_crc == 1


def test_error_bytes_are_decoded_into_words() -> None:
    assert describe_error(0) == ""
    assert "access error" in describe_error(PacketError.ACCESS)
    assert "data range" in describe_error(PacketError.DATA_RANGE | ALERT_BIT)
    assert "hardware error" in describe_error(ALERT_BIT)
    assert "unknown error number 9" in describe_error(9)
    assert all(e.words for e in PacketError)
