"""RehaStim 1 ScienceMode codec: the reference's example packets, round trips, stream splits, device acks."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fesrl.stim.sciencemode1 import (
    Ack,
    AckDecoder,
    ChannelListInit,
    ChannelListUpdate,
    ChannelPulse,
    DecodeError,
    Decoder,
    ErrorReason,
    Ident,
    SinglePulse,
    Stop,
    channel_mask,
    channels_of,
    decode,
    decode_ack,
    device_reply,
    encode,
    encode_ack,
    limit_violations,
)

# Examples from docs/reference/sciencemode.md, "ScienceMode 1" (X bits sent as 0).
REFERENCE_INIT = ChannelListInit(
    active_mask=19, low_frequency_mask=16, low_frequency_factor=1, group_time_code=7, main_time_code=98
)
EXAMPLES = [
    (SinglePulse(channel=3, pulse_width_us=200, current_ma=120), "E2 21 48 78"),
    (SinglePulse(channel=6, pulse_width_us=221, current_ma=55), "F9 51 5D 37"),
    (REFERENCE_INIT, "94 44 62 00 70 62"),
    (Stop(), "C0"),
]

FAST = settings(max_examples=60, deadline=None)

pulse_widths = st.sampled_from([0]) | st.integers(20, 500)
currents = st.integers(0, 63).map(lambda half: 2 * half)
pulses = st.builds(ChannelPulse, pulse_widths, currents, st.integers(0, 2))
single_pulses = st.builds(SinglePulse, st.integers(1, 8), pulse_widths, currents)


@st.composite
def inits(draw: st.DrawFn) -> ChannelListInit:
    """Initialisations that meet the device's timing rules."""
    channels = draw(st.lists(st.integers(1, 8), min_size=1, max_size=8, unique=True))
    lf = draw(st.lists(st.sampled_from(channels), unique=True))
    per_module = max(sum(1 for c in channels if c <= 4), sum(1 for c in channels if c > 4))
    gt = draw(st.integers(max(0, 3 * per_module - 3), 31))  # t2 = GT/2 + 1.5 >= 1.5 * per_module
    mt = draw(st.integers(3 * gt + 10, 2047))  # t1 >= 3 * t2 + 1.5 ms, so triplets fit too
    return ChannelListInit(channel_mask(channels), channel_mask(lf), draw(st.integers(0, 7)), gt, mt)


@st.composite
def sessions(draw: st.DrawFn) -> list:
    """A host command stream: an init, then updates sized for it, single pulses and stops."""
    init = draw(inits())
    n = len(init.active_channels)
    updates = st.lists(pulses, min_size=n, max_size=n).map(lambda ps: ChannelListUpdate(tuple(ps)))
    return [init, *draw(st.lists(updates | single_pulses | st.just(Stop()), max_size=6))]


@pytest.mark.parametrize(("command", "packet"), EXAMPLES)
def test_reference_examples_encode_and_decode_byte_exactly(command: object, packet: str) -> None:
    data = bytes.fromhex(packet)
    assert encode(command, device_limits=False) == data
    assert decode(data) == command
    assert Decoder().feed(data) == [command]


def test_example_values_and_timing() -> None:
    init = REFERENCE_INIT
    assert init.active_channels == (1, 2, 5)
    assert channels_of(init.low_frequency_mask) == (5,)
    assert (init.group_time_ms, init.main_time_ms) == (5.0, 50.0)
    assert ChannelListInit(1, main_time_code=38).main_time_ms == 20.0  # 50 Hz
    assert encode(init) == bytes.fromhex("94 44 62 00 70 62")  # within the device limits too
    assert encode(EXAMPLES[0][0]) == bytes.fromhex("E2 21 48 78")


def test_example_with_odd_current_is_refused_by_the_strict_encoder() -> None:
    with pytest.raises(ValueError, match="current_ma=55"):
        encode(EXAMPLES[1][0])


def test_update_layout() -> None:
    update = ChannelListUpdate((ChannelPulse(300, 40, mode=1), ChannelPulse(20, 2)))
    chk = (1 + 300 + 40 + 0 + 20 + 2) % 32
    expected = bytes([0xA0 | chk, 1 << 5 | 300 >> 7, 300 & 0x7F, 40, 0, 20, 2])
    assert encode(update) == expected
    decoder = Decoder(active_channel_count=2)
    assert decoder.feed(expected) == [update]


@pytest.mark.parametrize(
    ("ident", "ok", "byte"),
    [(Ident.INIT, True, 0x01), (Ident.UPDATE, True, 0x41), (Ident.STOP, True, 0x81), (Ident.SINGLE_PULSE, True, 0xC1),
     (Ident.SINGLE_PULSE, False, 0xC0), (Ident.INIT, False, 0x00)],
)  # fmt: skip
def test_acks(ident: Ident, ok: bool, byte: int) -> None:
    assert encode_ack(ident, ok) == bytes([byte])
    assert decode_ack(byte) == Ack(ident, ok)


def test_ack_decoder_flags_non_ack_bytes() -> None:
    assert AckDecoder().feed(b"\x01\x02\xc1") == [
        Ack(Ident.INIT, True),
        DecodeError(ErrorReason.NOT_AN_ACK, b"\x02"),
        Ack(Ident.SINGLE_PULSE, True),
    ]


@FAST
@given(sessions())
def test_round_trip(commands: list) -> None:
    decoder = Decoder()
    for command in commands:
        assert decoder.feed(encode(command)) == [command]
    assert decoder.active_channel_count == len(commands[0].active_channels)


@FAST
@given(sessions(), st.data())
def test_any_split_decodes_to_the_same_frames(commands: list, data: st.DataObject) -> None:
    stream = b"".join(encode(c) for c in commands)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=len(stream))))
    decoder = Decoder()
    frames = []
    for start, end in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        frames += decoder.feed(stream[start:end])
    assert frames == commands


@FAST
@given(sessions(), st.binary(max_size=20).map(lambda b: bytes(x & 0x7F for x in b)))
def test_garbage_before_a_frame_is_skipped(commands: list, garbage: bytes) -> None:
    decoder = Decoder()
    assert decoder.feed(garbage + b"".join(encode(c) for c in commands)) == commands
    assert decoder.skipped_bytes == len(garbage)


def _checksum_of(data: bytes) -> tuple[int, int]:
    """(sent, computed) checksum of a whole frame, read straight from the reference's bit tables."""
    bits = 0
    for byte in data:
        bits = bits << 7 | (byte & 0x7F)
    n = 7 * len(data)

    def field(lo: int, width: int) -> int:
        return bits >> (n - lo - width) & ((1 << width) - 1)

    if data[0] >> 5 & 3 == 0:
        return field(2, 3), (field(5, 3) + field(8, 8) + field(16, 8) + field(26, 5) + field(31, 11)) % 8
    if data[0] >> 5 & 3 == 3:
        return field(2, 5), (field(7, 3) + field(12, 9) + field(21, 7)) % 32
    total = sum(
        field(7 + 21 * i, 2) + field(12 + 21 * i, 9) + field(21 + 21 * i, 7) for i in range((len(data) - 1) // 3)
    )
    return field(2, 5), total % 32


@FAST
@given(st.sampled_from([0x80, 0xA0, 0xE0]), st.integers(0, 31), st.binary(min_size=6, max_size=6))
def test_decode_never_accepts_a_bad_checksum(ident_bits: int, low: int, rest: bytes) -> None:
    length = {0x80: 6, 0xA0: 7, 0xE0: 4}[ident_bits]
    data = bytes([ident_bits | low]) + bytes(b & 0x7F for b in (rest * 2)[: length - 1])
    sent, computed = _checksum_of(data)
    frame = decode(data)
    assert isinstance(frame, DecodeError) == (sent != computed)


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=200), st.none() | st.integers(0, 8))
def test_random_garbage_never_raises(garbage: bytes, channels: int | None) -> None:
    for frame in Decoder(channels).feed(garbage):
        if not isinstance(frame, DecodeError):
            assert limit_violations(frame, device_limits=False) == []
            assert decode(encode(frame, device_limits=False)) == frame


def test_truncated_frame_and_update_before_init() -> None:
    decoder = Decoder()
    update = bytes([0xA0, 0, 0, 0])
    frames = decoder.feed(update + bytes.fromhex("E2 21") + encode(Stop()))
    assert frames == [
        DecodeError(ErrorReason.UPDATE_WITHOUT_INIT, b"\xa0", Ident.UPDATE),
        DecodeError(ErrorReason.TRUNCATED, bytes.fromhex("E2 21"), Ident.SINGLE_PULSE),
        Stop(),
    ]
    assert decoder.skipped_bytes == 3


def test_device_replies() -> None:
    init = ChannelListInit(channel_mask([1, 2]), group_time_code=3, main_time_code=38)
    decoder = Decoder()
    ok_update = ChannelListUpdate((ChannelPulse(200, 20), ChannelPulse(0, 0)))
    out_of_range = encode(ChannelListUpdate((ChannelPulse(200, 127), ChannelPulse(10, 0))), device_limits=False)
    bad_checksum = bytes([encode(init)[0] ^ 0x01]) + encode(init)[1:]
    frames = decoder.feed(encode(init) + encode(ok_update) + out_of_range + bad_checksum + encode(Stop()))
    replies = [device_reply(frame, init) for frame in frames]
    assert replies == [b"\x01", b"\x41", b"\x40", b"\x00", b"\x81"]
    assert device_reply(ok_update) == b"\x40"  # an update with no initialisation in force
    assert device_reply(decode(bytes.fromhex("F9 51 5D 37"))) == b"\xc0"  # 55 mA: not a 2 mA step
    assert device_reply(DecodeError(ErrorReason.NOT_AN_ACK, b"\x02")) == b""


@pytest.mark.parametrize(
    ("command", "bad"),
    [
        (SinglePulse(1, 200, 127), "current_ma=127"),
        (SinglePulse(1, 200, 128), "current_ma=128"),
        (SinglePulse(1, 200, 3), "current_ma=3"),
        (SinglePulse(1, 200, -2), "current_ma=-2"),
        (SinglePulse(1, 10, 20), "pulse_width_us=10"),
        (SinglePulse(1, 501, 20), "pulse_width_us=501"),
        (SinglePulse(0, 200, 20), "channel=0"),
        (SinglePulse(9, 200, 20), "channel=9"),
        (ChannelListUpdate((ChannelPulse(200, 20, mode=3),)), "mode=3"),
        (ChannelListInit(1, group_time_code=32), "group_time_code=32"),
        (ChannelListInit(1, main_time_code=2048), "main_time_code=2048"),
        (ChannelListInit(1, low_frequency_factor=8), "low_frequency_factor=8"),
        (ChannelListInit(0b11, group_time_code=0), "group time 1.5 ms"),
        (ChannelListInit(1, group_time_code=10, main_time_code=10), "main time 6.0 ms"),
    ],
)
def test_range_errors_name_the_bad_value(command: object, bad: str) -> None:
    with pytest.raises(ValueError, match=bad):
        encode(command)


def test_field_width_errors_even_without_device_limits() -> None:
    with pytest.raises(ValueError, match="pulse_width_us=512"):
        encode(SinglePulse(1, 512, 0), device_limits=False)
    assert encode(SinglePulse(1, 511, 127), device_limits=False)


def test_update_timing_needs_room_for_triplets() -> None:
    init = ChannelListInit(1, group_time_code=7, main_time_code=21)  # t2 5 ms, t1 11.5 ms
    assert limit_violations(ChannelListUpdate((ChannelPulse(200, 20, mode=1),)), init=init) == []
    assert limit_violations(ChannelListUpdate((ChannelPulse(200, 20, mode=2),)), init=init)
    assert limit_violations(ChannelListUpdate((ChannelPulse(200, 20), ChannelPulse(200, 20))), init=init)
