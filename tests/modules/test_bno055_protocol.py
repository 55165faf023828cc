"""BNO055 UART codec: datasheet byte layouts, stream splits, stray bytes, quaternion scaling, device-side decoding."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fesrl.sensors import bno055_protocol as proto
from fesrl.sensors.bno055_protocol import (
    OperationMode,
    ReadRequest,
    ReadResponse,
    Register,
    RequestDecoder,
    RequestError,
    ResponseDecoder,
    ResponseError,
    ResponseErrorReason,
    Status,
    StatusResponse,
    WriteRequest,
)


def test_constants_match_the_datasheet() -> None:
    assert proto.BAUD_RATE == 115200
    assert (proto.START_BYTE, proto.OP_WRITE, proto.OP_READ) == (0xAA, 0x00, 0x01)
    assert (proto.READ_RESPONSE, proto.STATUS_RESPONSE) == (0xBB, 0xEE)
    assert proto.CHIP_ID_VALUE == 0xA0 and proto.QUATERNION_LSB_PER_UNIT == 16384
    assert [int(s) for s in Status] == list(range(1, 11))
    assert (Register.CHIP_ID, Register.PAGE_ID, Register.QUA_DATA_W_LSB) == (0x00, 0x07, 0x20)
    assert (Register.CALIB_STAT, Register.SYS_STATUS, Register.OPR_MODE) == (0x35, 0x39, 0x3D)
    assert (OperationMode.CONFIG, OperationMode.NDOF) == (0x00, 0x0C)
    assert OperationMode.NDOF.is_fusion and OperationMode.IMU.is_fusion and not OperationMode.AMG.is_fusion


def test_host_requests_bytes() -> None:
    assert proto.encode_read(Register.CHIP_ID, 1) == bytes.fromhex("AA 01 00 01")
    assert proto.encode_read(Register.QUA_DATA_W_LSB, 8) == bytes.fromhex("AA 01 20 08")
    assert proto.encode_write(Register.OPR_MODE, [OperationMode.NDOF]) == bytes.fromhex("AA 00 3D 01 0C")
    assert proto.encode_write(0x55, bytes(128))[:4] == bytes.fromhex("AA 00 55 80")


@pytest.mark.parametrize(
    ("call", "args"),
    [
        (proto.encode_read, (0, 0)),
        (proto.encode_read, (0, 129)),
        (proto.encode_read, (256, 1)),
        (proto.encode_write, (0x3D, b"")),
        (proto.encode_write, (0x3D, bytes(129))),
        (proto.encode_write, (-1, b"\x00")),
    ],
)
def test_host_requests_out_of_range_raise(call, args) -> None:
    with pytest.raises(ValueError):
        call(*args)


def test_decoder_read_and_status_frames() -> None:
    frames = ResponseDecoder().feed(bytes.fromhex("BB 01 A0 EE 01 EE 07"))
    assert frames == [ReadResponse(b"\xa0"), StatusResponse(Status.WRITE_SUCCESS), StatusResponse(0x07)]
    assert frames[1].ok and not frames[2].ok and frames[2].name == "BUS_OVER_RUN_ERROR"
    assert StatusResponse(0x42).name == "unknown status 0x42"


def test_decoder_holds_partial_frames_and_payload_may_contain_header_bytes() -> None:
    decoder = ResponseDecoder()
    assert decoder.feed(bytes.fromhex("BB 03 EE")) == [] and decoder.pending == 3
    assert decoder.feed(bytes.fromhex("BB AA")) == [ReadResponse(bytes.fromhex("EE BB AA"))]
    assert decoder.pending == 0


def test_decoder_reports_each_stray_byte_then_resyncs() -> None:
    frames = ResponseDecoder().feed(bytes.fromhex("00 FF BB 00 BB 01 05"))
    assert frames == [
        ResponseError(ResponseErrorReason.UNEXPECTED_BYTE, b"\x00"),
        ResponseError(ResponseErrorReason.UNEXPECTED_BYTE, b"\xff"),
        ResponseError(ResponseErrorReason.ZERO_LENGTH, b"\xbb\x00"),
        ReadResponse(b"\x05"),
    ]


def test_decoder_reset_drops_a_partial_frame() -> None:
    decoder = ResponseDecoder()
    decoder.feed(b"\xbb\x08\x00")
    decoder.reset()
    assert decoder.feed(b"\xee\x01") == [StatusResponse(1)]


responses = st.one_of(
    st.binary(min_size=1, max_size=128).map(proto.encode_read_response),
    st.integers(0, 255).map(proto.encode_status),
    st.binary(min_size=1, max_size=3),  # noise
)


@given(st.lists(responses, max_size=8), st.lists(st.integers(0, 2000), max_size=6))
def test_decoder_is_split_invariant(chunks: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(chunks)
    whole = ResponseDecoder().feed(stream)
    decoder, pieces, start = ResponseDecoder(), [], 0
    for cut in sorted(c % (len(stream) + 1) for c in cuts):
        pieces += decoder.feed(stream[start:cut])
        start = cut
    assert pieces + decoder.feed(stream[start:]) == whole


@given(st.binary(min_size=1, max_size=128))
def test_read_responses_round_trip(data: bytes) -> None:
    assert ResponseDecoder().feed(proto.encode_read_response(data)) == [ReadResponse(data)]


def test_quaternion_scaling_is_two_to_the_fourteen() -> None:
    assert proto.encode_quaternion((1.0, 0.0, 0.0, 0.0)) == bytes.fromhex("00 40 00 00 00 00 00 00")
    assert proto.encode_quaternion((-1.0, 0.5, 0.0, -0.25)) == struct.pack("<4h", -16384, 8192, 0, -4096)
    assert proto.decode_quaternion(bytes.fromhex("00 C0 00 20 00 00 00 F0")) == (-1.0, 0.5, 0.0, -0.25)
    assert proto.encode_quaternion((3.0, -3.0, 0, 0)) == struct.pack("<4h", 32767, -32768, 0, 0)  # clipped
    with pytest.raises(ValueError):
        proto.decode_quaternion(bytes(7))


@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_quaternion_round_trip_within_half_an_lsb(q: list[float]) -> None:
    back = proto.decode_quaternion(proto.encode_quaternion(q))
    assert all(abs(a - b) <= 0.5 / proto.QUATERNION_LSB_PER_UNIT + 1e-12 for a, b in zip(q, back, strict=True))


# -- device side ------------------------------------------------------------------------------------------------


def test_request_decoder_reads_and_writes() -> None:
    stream = proto.encode_read(0x20, 8) + proto.encode_write(0x3D, [0x0C]) + proto.encode_write(0x55, bytes(22))
    assert RequestDecoder().feed(stream) == [
        ReadRequest(0x20, 8),
        WriteRequest(0x3D, b"\x0c"),
        WriteRequest(0x55, bytes(22)),
    ]


def test_request_decoder_errors_match_the_chip_statuses() -> None:
    frames = RequestDecoder().feed(bytes.fromhex("55 AA 02 AA 01 00 00 AA 00 3D 81 AA 01 00 01"))
    assert [f.status for f in frames[:-1] if isinstance(f, RequestError)] == [
        Status.WRONG_START_BYTE,  # 55
        Status.WRONG_START_BYTE,  # AA before a bad operation byte
        Status.WRONG_START_BYTE,  # 02
        Status.MIN_LENGTH_ERROR,
        Status.MAX_LENGTH_ERROR,
    ]
    assert frames[-1] == ReadRequest(0x00, 1)


def test_request_decoder_expire_gives_receive_character_timeout() -> None:
    decoder = RequestDecoder()
    assert decoder.expire() is None
    assert decoder.feed(bytes.fromhex("AA 00 3D 01")) == [] and decoder.pending == 4
    assert decoder.expire() == RequestError(Status.RECEIVE_CHARACTER_TIMEOUT, bytes.fromhex("AA 00 3D 01"))
    assert decoder.feed(proto.encode_read(0, 1)) == [ReadRequest(0, 1)]


requests = st.one_of(
    st.builds(proto.encode_read, st.integers(0, 255), st.integers(1, 128)),
    st.builds(proto.encode_write, st.integers(0, 255), st.binary(min_size=1, max_size=32)),
    st.binary(min_size=1, max_size=3),
)


@given(st.lists(requests, max_size=8), st.lists(st.integers(0, 500), max_size=6))
def test_request_decoder_is_split_invariant(chunks: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(chunks)
    whole = RequestDecoder().feed(stream)
    decoder, pieces, start = RequestDecoder(), [], 0
    for cut in sorted(c % (len(stream) + 1) for c in cuts):
        pieces += decoder.feed(stream[start:cut])
        start = cut
    assert pieces + decoder.feed(stream[start:]) == whole


@given(st.integers(0, 255), st.binary(min_size=1, max_size=128))
def test_write_requests_round_trip(register: int, data: bytes) -> None:
    assert RequestDecoder().feed(proto.encode_write(register, data)) == [WriteRequest(register, data)]
