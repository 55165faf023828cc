"""RehaStim 2 "ScienceMode2" framing: start/stop bytes, byte stuffing, CRC-8 (docs/reference/sciencemode.md, SM 2).

A packet on the wire is ``F0 | 81 CRC^55 | 81 LEN^55 | payload | 0F``. The payload (packet number, command, data)
is byte-stuffed: each ``F0``, ``0F``, ``81`` or ``55`` is sent as ``81`` and the byte XOR ``55``. CRC-8 (polynomial
0x07, initial value 0) and LEN are taken over the stuffed payload; both are always sent stuffed.

Decoding checks CRC and LEN over the payload exactly as received, so senders that stuff more bytes than needed
(``pysciencemode`` also stuffs ``0A``) are accepted: any byte after ``81`` is unstuffed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

START = 0xF0
STOP = 0x0F
STUFFING = 0x81
STUFFING_KEY = 0x55
STUFFED_BYTES = frozenset({START, STOP, STUFFING, STUFFING_KEY})
"""Payload bytes that must be stuffed (reference, "Byte stuffing")."""
CRC_POLYNOMIAL = 0x07
MIN_PAYLOAD = 2
"""Packet number and command: the shortest payload."""
_HEADER = 5
"""``F0 81 CRC^55 81 LEN^55``."""


class FrameErrorReason(enum.Enum):
    """Why a frame was rejected."""

    BAD_HEADER = "the bytes after the start byte are not 81 CRC 81 LEN"
    BAD_LENGTH = "payload length differs from LEN, or is shorter than packet number and command"
    BAD_CRC = "CRC-8 of the payload differs from CRC"
    BAD_STUFFING = "81 at the end of the payload"
    TRUNCATED = "a start byte arrived before the stop byte"


@dataclass(frozen=True)
class RawFrame:
    """A frame with good length and CRC: the unstuffed payload and the frame's bytes as received."""

    payload: bytes
    wire: bytes = field(compare=False)


@dataclass(frozen=True)
class FrameError:
    """A rejected frame, with its bytes as received; decoding goes on with the next start byte."""

    reason: FrameErrorReason
    wire: bytes


def crc8(data: bytes) -> int:
    """CRC-8, polynomial 0x07, initial value 0, no reflection, no final XOR."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc << 1 ^ CRC_POLYNOMIAL if crc & 0x80 else crc << 1) & 0xFF
    return crc


def stuff(data: bytes, stuffed: frozenset[int] = STUFFED_BYTES) -> bytes:
    """Replace each byte in ``stuffed`` by ``81`` and the byte XOR ``55``."""
    out = bytearray()
    for byte in data:
        out += bytes([STUFFING, byte ^ STUFFING_KEY]) if byte in stuffed else bytes([byte])
    return bytes(out)


def unstuff(data: bytes) -> bytes:
    """Inverse of ``stuff`` for any stuffed set: the byte after each ``81`` is XORed with ``55``.

    Raises:
        ValueError: if ``data`` ends in an unpaired ``81``.
    """
    out, escaped = bytearray(), False
    for byte in data:
        if escaped:
            out.append(byte ^ STUFFING_KEY)
            escaped = False
        elif byte == STUFFING:
            escaped = True
        else:
            out.append(byte)
    if escaped:
        raise ValueError("stuffed data ends in an unpaired 0x81")
    return bytes(out)


def build_frame(payload: bytes) -> bytes:
    """The wire bytes of one frame for an unstuffed ``payload`` (packet number, command, data)."""
    body = stuff(payload)
    if len(body) > 0xFF:
        raise ValueError(f"stuffed payload of {len(body)} bytes does not fit the 1-byte LEN")
    header = bytes([START, STUFFING, crc8(body) ^ STUFFING_KEY, STUFFING, len(body) ^ STUFFING_KEY])
    return header + body + bytes([STOP])


class FrameDecoder:
    """Incremental frame splitter for either direction; bytes may arrive in any split.

    Bytes before a start byte are skipped (counted in ``skipped_bytes``). In the header, the byte after each ``81``
    is a value even if it equals ``F0`` or ``0F``; in the payload an unstuffed ``F0`` always starts a new frame, so
    a corrupted frame costs at most itself.
    """

    def __init__(self) -> None:
        self.skipped_bytes = 0
        self._frame: bytearray | None = None

    def feed(self, data: bytes) -> list[RawFrame | FrameError]:
        """Consume ``data``; return the frames it completed, in order."""
        out: list[RawFrame | FrameError] = []
        for byte in data:
            frame = self._frame
            if frame is None:
                if byte == START:
                    self._frame = bytearray([byte])
                else:
                    self.skipped_bytes += 1
                continue
            in_header = len(frame) < _HEADER
            escaped = frame[-1] == STUFFING and _is_escape(frame)
            if byte == START and not (in_header and escaped):
                out.append(FrameError(FrameErrorReason.TRUNCATED, bytes(frame)))
                self._frame = bytearray([byte])
                continue
            frame.append(byte)
            if in_header:
                if len(frame) in (2, 4) and byte != STUFFING:
                    out.append(FrameError(FrameErrorReason.BAD_HEADER, bytes(frame)))
                    self._frame = None
            elif byte == STOP and not escaped:
                out.append(_check(bytes(frame)))
                self._frame = None
            elif len(frame) > _HEADER + (frame[4] ^ STUFFING_KEY):
                out.append(FrameError(FrameErrorReason.BAD_LENGTH, bytes(frame)))
                self._frame = None
        return out


def _is_escape(frame: bytearray) -> bool:
    """Whether the ``81`` that ends ``frame`` escapes the next byte (it is not itself an escaped value)."""
    if len(frame) <= _HEADER:
        return len(frame) in (2, 4)
    run = 0
    for byte in reversed(frame[_HEADER:]):
        if byte != STUFFING:
            break
        run += 1
    return run % 2 == 1


def _check(wire: bytes) -> RawFrame | FrameError:
    """Validate a complete frame ``F0 81 c 81 l body 0F``."""
    body = wire[_HEADER:-1]
    if len(body) != wire[4] ^ STUFFING_KEY:
        return FrameError(FrameErrorReason.BAD_LENGTH, wire)
    if crc8(body) != wire[2] ^ STUFFING_KEY:
        return FrameError(FrameErrorReason.BAD_CRC, wire)
    try:
        payload = unstuff(body)
    except ValueError:
        return FrameError(FrameErrorReason.BAD_STUFFING, wire)
    if len(payload) < MIN_PAYLOAD:
        return FrameError(FrameErrorReason.BAD_LENGTH, wire)
    return RawFrame(payload, wire)
