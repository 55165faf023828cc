"""RehaStim 2 ScienceMode2 codec: reference examples, stuffing, CRC, stream splits, garbage, limits."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fesrl.stim.sciencemode2 import (
    Ack,
    ChannelPulse,
    Command,
    Decoder,
    GetStimulationMode,
    GetStimulationModeAck,
    Init,
    InitChannelListMode,
    Packet,
    PacketError,
    PacketErrorReason,
    Result,
    SinglePulse,
    StartChannelListMode,
    StimulationError,
    StimulationErrorCode,
    StopChannelListMode,
    UnknownCommand,
    Watchdog,
    ack_for,
    decode_payload,
    device_result,
    encode,
)
from fesrl.stim.sciencemode2_framing import (
    STUFFED_BYTES,
    FrameDecoder,
    FrameErrorReason,
    build_frame,
    crc8,
    stuff,
    unstuff,
)

FAST = settings(max_examples=60, deadline=None)

# Examples from docs/reference/sciencemode.md, "ScienceMode 2".
EXAMPLES = [
    (Packet(1, Watchdog()), "F0 81 5C 81 57 01 04 0F"),
    (Packet(0, Ack(Command.INIT_ACK, Result.OK)), "F0 81 7F 81 56 00 02 00 0F"),
]

pulse_settings = st.just((0, 0)) | st.tuples(st.integers(20, 500), st.integers(0, 130))
"""(pulse width us, current mA): 0 us only with 0 mA."""
channel_pulses = st.builds(lambda pw_i, mode: ChannelPulse(pw_i[0], pw_i[1], mode), pulse_settings, st.integers(0, 2))
byte = st.integers(0, 255)
signed = st.integers(-128, 127)
messages = st.one_of(
    st.builds(Init, byte),
    st.builds(Ack, st.sampled_from([Command.INIT_ACK, *(Command(c) for c in (31, 33, 35, 37))]), signed),
    st.builds(UnknownCommand, st.binary(max_size=8)),
    st.just(Watchdog()),
    st.just(GetStimulationMode()),
    st.builds(GetStimulationModeAck, signed, st.integers(0, 2)),
    st.builds(
        InitChannelListMode,
        st.integers(1, 255),
        byte,
        st.integers(0, 7),
        byte,
        st.just(0) | st.integers(14, 2048),
        st.integers(0, 1),
    ),
    st.builds(StartChannelListMode, st.lists(channel_pulses, min_size=1, max_size=8).map(tuple)),
    st.just(StopChannelListMode()),
    st.builds(lambda ch, pw_i: SinglePulse(ch, *pw_i), st.integers(1, 8), pulse_settings),
    st.builds(StimulationError, st.sampled_from(list(StimulationErrorCode))),
)
packets = st.builds(Packet, byte, messages)
wires = packets.map(lambda p: encode(p.message, p.number))


def _wire_is_valid(wire: bytes) -> bool:
    body = wire[5:-1]
    return crc8(body) == wire[2] ^ 0x55 and len(body) == wire[4] ^ 0x55


@pytest.mark.parametrize(("packet", "wire"), EXAMPLES)
def test_reference_examples_encode_and_decode_byte_exactly(packet: Packet, wire: str) -> None:
    data = bytes.fromhex(wire)
    assert encode(packet.message, packet.number) == data
    assert Decoder().feed(data) == [packet]


def test_crc8_check_value() -> None:
    assert crc8(b"123456789") == 0xF4  # CRC-8, polynomial 0x07, init 0
    assert crc8(b"\x01\x04") == 0x5C ^ 0x55  # the watchdog example


def test_stuffed_payload_sets_crc_and_length() -> None:
    wire = encode(StimulationError(StimulationErrorCode.ELECTRODE_ERROR), 0xF0)
    assert wire == bytes([0xF0, 0x81, crc8(b"\x81\xa5\x26\xfe") ^ 0x55, 0x81, 4 ^ 0x55, 0x81, 0xA5, 0x26, 0xFE, 0x0F])
    assert Decoder().feed(wire) == [Packet(0xF0, StimulationError(-2))]


def test_init_channel_list_mode_layout() -> None:
    message = InitChannelListMode(0b101, 0b100, 2, 1, main_interval_code=300, execution=1)
    assert build_frame(bytes([7, 30, 2, 0b101, 0b100, 1, 1, 44, 1])) == encode(message, 7)


def test_start_and_single_pulse_layout() -> None:
    start = StartChannelListMode((ChannelPulse(300, 40, mode=1), ChannelPulse(20, 130)))
    assert build_frame(bytes([3, 32, 1, 1, 44, 40, 0, 0, 20, 130])) == encode(start, 3)
    assert build_frame(bytes([4, 36, 7, 1, 244, 0])) == encode(SinglePulse(8, 500, 0), 4)


@FAST
@given(st.binary(max_size=80))
def test_stuffing_is_invertible_and_hides_framing_bytes(data: bytes) -> None:
    stuffed = stuff(data)
    assert unstuff(stuffed) == data
    assert not {0xF0, 0x0F, 0x55} & set(stuffed)
    assert unstuff(stuff(data, STUFFED_BYTES | {0x0A})) == data  # pysciencemode also stuffs 0A


def test_unstuff_rejects_a_dangling_escape() -> None:
    with pytest.raises(ValueError, match="0x81"):
        unstuff(b"\x01\x81")


@FAST
@given(packets)
def test_round_trip(packet: Packet) -> None:
    wire = encode(packet.message, packet.number)
    (decoded,) = Decoder().feed(wire)
    assert decoded == packet
    assert decoded.wire == wire


def test_every_packet_number_frames_even_when_crc_is_a_framing_byte() -> None:
    wires = [encode(Watchdog(), number) for number in range(256)]
    assert {wire[2] for wire in wires} >= {0xF0, 0x0F}  # the header escapes carry framing bytes too
    assert Decoder().feed(b"".join(wires)) == [Packet(number, Watchdog()) for number in range(256)]


@FAST
@given(st.lists(packets, max_size=8), st.data())
def test_any_split_decodes_to_the_same_packets(stream_packets: list[Packet], data: st.DataObject) -> None:
    stream = b"".join(encode(p.message, p.number) for p in stream_packets)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=len(stream))))
    decoder = Decoder()
    out = []
    for start, end in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        out += decoder.feed(stream[start:end])
    assert out == stream_packets


@FAST
@given(st.binary(max_size=30).filter(lambda b: 0xF0 not in b), packets)
def test_garbage_before_a_frame_is_skipped(garbage: bytes, packet: Packet) -> None:
    decoder = Decoder()
    assert decoder.feed(garbage + encode(packet.message, packet.number)) == [packet]
    assert decoder.skipped_bytes == len(garbage)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=12) | st.sampled_from([b"\xf0\x81", b"\x81", b"\x0f"]) | wires, max_size=30))
def test_random_garbage_never_raises_nor_yields_a_bad_crc(chunks: list[bytes]) -> None:
    for item in Decoder().feed(b"".join(chunks)):
        assert isinstance(item, Packet | PacketError)
        if isinstance(item, Packet):
            assert _wire_is_valid(item.wire)


@FAST
@given(packets, packets, st.integers(0, 200), st.integers(1, 255))
def test_a_corrupted_frame_is_reported_and_the_next_one_decodes(
    first: Packet, second: Packet, position: int, flip: int
) -> None:
    wire = bytearray(encode(first.message, first.number))
    wire[1 + position % (len(wire) - 2)] ^= flip
    out = Decoder().feed(bytes(wire) + encode(second.message, second.number))
    assert out[-1] == second
    assert all(isinstance(item, PacketError) or _wire_is_valid(item.wire) for item in out)


def test_bad_crc_bad_length_and_truncation_are_decodable_errors() -> None:
    good = encode(Watchdog(), 1)
    bad_crc = good[:2] + bytes([good[2] ^ 1]) + good[3:]
    bad_length = good[:4] + bytes([good[4] ^ 1]) + good[5:]  # LEN 3 for a 2-byte payload
    cut = good[:-2]
    out = Decoder().feed(bad_crc + bad_length + cut + good)
    reasons = [item.reason for item in out[:-1]]
    assert reasons == [FrameErrorReason.BAD_CRC, FrameErrorReason.BAD_LENGTH, FrameErrorReason.TRUNCATED]
    assert out[-1] == Packet(1, Watchdog())


def test_bad_header_and_overlong_frame() -> None:
    frames = FrameDecoder().feed(b"\xf0\x00" + b"\xf0\x81\x55\x81\x57\x01\x04\x05\x0f")
    assert [f.reason for f in frames] == [FrameErrorReason.BAD_HEADER, FrameErrorReason.BAD_LENGTH]


def test_unknown_command_and_bad_payload() -> None:
    out = Decoder().feed(build_frame(bytes([9, 99])) + build_frame(bytes([9, 4, 0])))
    assert out[0] == PacketError(PacketErrorReason.UNKNOWN_COMMAND, out[0].wire, 9, 99)
    assert out[1].reason is PacketErrorReason.BAD_PAYLOAD
    assert decode_payload(bytes([1, 32, 0, 0, 20])) is PacketErrorReason.BAD_PAYLOAD


def _pysciencemode_frame(number: int, command: int, data: list[int]) -> bytes:
    """A frame built the way pysciencemode's ``packet_construction`` builds it (utils.py, read for this test)."""
    special = {0xF0, 0x0F, 0x81, 0x55, 0x0A}
    head = [b ^ 0x55 if b in special else b for b in (number, command)]  # XORed in place, no 81
    body = bytes(head) + b"".join(bytes([0x81, b ^ 0x55]) if b in special else bytes([b]) for b in data)
    return bytes([0xF0, 0x81, crc8(body) ^ 0x55, 0x81, len(body) ^ 0x55]) + body + b"\x0f"


def test_accepts_what_pysciencemode_sends() -> None:
    start = _pysciencemode_frame(0x0A, 32, [0, 0, 0x0A, 10])
    get_mode = _pysciencemode_frame(3, 10, [])
    out = Decoder().feed(start + get_mode)
    assert out == [
        Packet(0x0A ^ 0x55, StartChannelListMode((ChannelPulse(10, 10),))),
        Packet(3, GetStimulationMode()),
    ]
    assert isinstance(Decoder(accept_in_place_xor=False).feed(get_mode)[0], PacketError)


def test_device_results_and_acks() -> None:
    too_strong = build_frame(bytes([5, 36, 0, 0, 200, 131]))
    (packet,) = Decoder().feed(too_strong)
    assert packet == Packet(5, SinglePulse(1, 200, 131))
    assert device_result(packet.message) is Result.PARAMETER_ERROR
    assert device_result(SinglePulse(1, 200, 130)) is Result.OK
    reply = encode(ack_for(Command.SINGLE_PULSE, device_result(packet.message)), packet.number)
    assert Decoder().feed(reply) == [Packet(5, Ack(Command.SINGLE_PULSE_ACK, Result.PARAMETER_ERROR))]
    assert reply[-2] == 0xFE


@pytest.mark.parametrize(
    ("message", "bad"),
    [
        (SinglePulse(1, 200, 131), "current_ma=131"),
        (SinglePulse(1, 200, -1), "current_ma=-1"),
        (SinglePulse(1, 19, 10), "pulse_width_us=19"),
        (SinglePulse(1, 501, 10), "pulse_width_us=501"),
        (SinglePulse(1, 0, 10), "pulse_width_us=0"),
        (SinglePulse(0, 200, 10), "channel=0"),
        (SinglePulse(9, 200, 10), "channel=9"),
        (StartChannelListMode((ChannelPulse(200, 10, mode=3),)), "mode=3"),
        (StartChannelListMode(()), "0 pulses"),
        (InitChannelListMode(1, main_interval_code=13), "main_interval_code=13"),
        (InitChannelListMode(1, main_interval_code=2049), "main_interval_code=2049"),
        (InitChannelListMode(0), "active_mask=0"),
        (InitChannelListMode(1, low_frequency_factor=8), "low_frequency_factor=8"),
        (InitChannelListMode(1, inter_pulse_code=256), "inter_pulse_code=256"),
        (Ack(Command.WATCHDOG), "not a plain ack"),
        (Ack(Command.INIT_ACK, 128), "result=128"),
        (StimulationError(-129), "code=-129"),
    ],
)
def test_range_errors_name_the_bad_value(message: object, bad: str) -> None:
    with pytest.raises(ValueError, match=bad):
        encode(message, 0)


def test_packet_number_range() -> None:
    with pytest.raises(ValueError, match="packet number=256"):
        encode(Watchdog(), 256)
