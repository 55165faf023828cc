"""RehaStim 1 "ScienceMode" codec: pure bytes in, bytes out (docs/reference/sciencemode.md, "ScienceMode 1").

Host to device, every packet is a bit stream of 7-bit groups packed MSB first: the first byte has bit 7 set, every
later byte bit 7 clear. A 2-bit ``Ident`` names the command. Device to host, each command is answered by one
acknowledgement byte: bits 7-6 the ``Ident`` acknowledged, bit 0 set for OK.

Both sides live here: the host encodes commands and decodes acks; the device (and the emulator) decodes commands
with ``Decoder`` and answers with ``device_reply``. ScienceMode 1 has no device watchdog: stimulation runs until
the host sends a stop.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

# Bit layouts after the 2-bit Ident, MSB first; X bits are sent as 0 (reference, "ScienceMode 1" tables).
_IDENT_BITS = 2
_FRAME_BIT = 0x80
_PAYLOAD_BITS = 7
_PW_BITS = 9
_CURRENT_BITS = 7
_MODE_BITS = 2
_INIT_WIDTHS = (3, 3, 8, 8, 2, 5, 11)
"""Chk NF ChStim ChLf X GT MT."""
_SINGLE_PULSE_WIDTHS = (5, 3, 2, _PW_BITS, _CURRENT_BITS)
"""Chk CH X PW I."""
_UPDATE_CHANNEL_WIDTHS = (_MODE_BITS, 3, _PW_BITS, _CURRENT_BITS)
"""Mode X PW I, per active channel after the 5-bit Chk."""


def _update_widths(n_channels: int) -> tuple[int, ...]:
    return (5, *(_UPDATE_CHANNEL_WIDTHS * n_channels))


CHANNELS = 8
"""Channels 1-8: module A is channels 1-4, module B channels 5-8 (reference, "Device limits")."""
MODULE_SIZE = 4
_ALL_CHANNELS = (1 << CHANNELS) - 1
MAX_CURRENT_MA = 126
"""Device current limit, in mA, in steps of ``CURRENT_STEP_MA`` (reference, "Device limits")."""
CURRENT_STEP_MA = 2
MIN_PULSE_WIDTH_US = 20
"""Smallest non-zero pulse width, in us; 0 means no pulse (reference, "Device limits")."""
MAX_PULSE_WIDTH_US = 500
MAX_LOW_FREQUENCY_FACTOR = 7
MAX_GROUP_TIME_CODE = 31
MAX_MAIN_TIME_CODE = 2047
SLOT_MS = 1.5
"""Time each active channel of a module takes in a group, in ms: ``t2 >= SLOT_MS * channels in a module``."""
GROUP_TIME_OFFSET_MS = 1.5
"""``t2 = GT * 0.5 ms + 1.5 ms`` (reference, "Channel-list initialisation")."""
MAIN_TIME_OFFSET_MS = 1.0
"""``t1 = MT * 0.5 ms + 1 ms``; 50 Hz is MT = 38 (reference, "Channel-list initialisation")."""
TIME_STEP_MS = 0.5
STOP_BYTE = 0xC0
"""The whole stop command (reference, "Stop (Ident 10)")."""


class Ident(enum.IntEnum):
    """Command identifier, bits 6-5 of a command's first byte and bits 7-6 of its ack."""

    INIT = 0
    UPDATE = 1
    STOP = 2
    SINGLE_PULSE = 3


class PulseMode(enum.IntEnum):
    """Pulses per channel in each group."""

    SINGLE = 0
    DOUBLET = 1
    TRIPLET = 2


class ErrorReason(enum.Enum):
    """Why bytes did not decode to a command or an ack."""

    BAD_CHECKSUM = "bad checksum"
    TRUNCATED = "frame cut short by the next frame's first byte"
    UPDATE_WITHOUT_INIT = "channel-list update before any channel-list initialisation"
    MALFORMED = "reserved bits set"
    NOT_AN_ACK = "byte is not an acknowledgement"


def channel_mask(channels: tuple[int, ...] | list[int]) -> int:
    """Bit mask of 1-based channel numbers (bit 0 = channel 1)."""
    mask = 0
    for channel in channels:
        if not 1 <= channel <= CHANNELS:
            raise ValueError(f"channel must be in 1..{CHANNELS}, got {channel}")
        mask |= 1 << (channel - 1)
    return mask


def channels_of(mask: int) -> tuple[int, ...]:
    """1-based channel numbers set in ``mask``, ascending."""
    return tuple(bit + 1 for bit in range(CHANNELS) if mask >> bit & 1)


@dataclass(frozen=True)
class ChannelListInit:
    """Channel List Mode initialisation (Ident 00). Fields are the wire codes; properties give times in ms.

    Attributes:
        active_mask: active channels, bit 0 = channel 1.
        low_frequency_mask: channels stimulated only every ``low_frequency_factor + 1``-th main period.
        low_frequency_factor: NF, 0-7.
        group_time_code: GT, 0-31; inter-pulse time in a group ``t2 = GT * 0.5 + 1.5`` ms.
        main_time_code: MT, 0-2047; main period ``t1 = MT * 0.5 + 1`` ms (38 gives 20 ms, 50 Hz).
    """

    active_mask: int
    low_frequency_mask: int = 0
    low_frequency_factor: int = 0
    group_time_code: int = 0
    main_time_code: int = 38

    @property
    def active_channels(self) -> tuple[int, ...]:
        return channels_of(self.active_mask)

    @property
    def group_time_ms(self) -> float:
        return self.group_time_code * TIME_STEP_MS + GROUP_TIME_OFFSET_MS

    @property
    def main_time_ms(self) -> float:
        return self.main_time_code * TIME_STEP_MS + MAIN_TIME_OFFSET_MS


@dataclass(frozen=True)
class ChannelPulse:
    """One active channel's setting in an update: ``mode`` (``PulseMode``), pulse width in us, current in mA."""

    pulse_width_us: int
    current_ma: int
    mode: int = PulseMode.SINGLE


@dataclass(frozen=True)
class ChannelListUpdate:
    """Channel List Mode update (Ident 01): one ``ChannelPulse`` per active channel, ascending channel order.

    The first update after an initialisation starts stimulation.
    """

    pulses: tuple[ChannelPulse, ...]


@dataclass(frozen=True)
class Stop:
    """Stop Channel List Mode (Ident 10)."""


@dataclass(frozen=True)
class SinglePulse:
    """One pulse on one channel (Ident 11): ``channel`` 1-8, pulse width in us, current in mA."""

    channel: int
    pulse_width_us: int
    current_ma: int


@dataclass(frozen=True)
class Ack:
    """The device's one-byte answer: which command it acknowledges and whether it was accepted."""

    ident: Ident
    ok: bool


@dataclass(frozen=True)
class DecodeError:
    """Bytes that did not decode; ``ident`` is the command they claimed to be, when known."""

    reason: ErrorReason
    raw: bytes
    ident: Ident | None = None


Command = ChannelListInit | ChannelListUpdate | Stop | SinglePulse
Frame = Command | DecodeError


def _pack(ident: Ident, values: list[int], widths: tuple[int, ...]) -> bytes:
    """Pack fields MSB first after the Ident into 7-bit groups; set bit 7 of the first byte."""
    bits, n_bits = int(ident), _IDENT_BITS
    for value, width in zip(values, widths, strict=True):
        bits, n_bits = bits << width | value, n_bits + width
    n_bytes = -(-n_bits // _PAYLOAD_BITS)
    bits <<= n_bytes * _PAYLOAD_BITS - n_bits
    out = bytearray(bits >> (_PAYLOAD_BITS * (n_bytes - 1 - i)) & 0x7F for i in range(n_bytes))
    out[0] |= _FRAME_BIT
    return bytes(out)


def _unpack(data: bytes, widths: tuple[int, ...]) -> list[int]:
    """Inverse of ``_pack``: the field values after the Ident, in order."""
    bits = 0
    for byte in data:
        bits = bits << _PAYLOAD_BITS | (byte & 0x7F)
    remaining = len(data) * _PAYLOAD_BITS - _IDENT_BITS
    values = []
    for width in widths:
        remaining -= width
        values.append(bits >> remaining & ((1 << width) - 1))
    return values


def _pulse_violations(where: str, pulse_width_us: int, current_ma: int, device_limits: bool) -> list[str]:
    out = []
    if not 0 <= pulse_width_us < 1 << _PW_BITS:
        out.append(f"{where}pulse_width_us={pulse_width_us} does not fit {_PW_BITS} bits")
    elif device_limits and not (pulse_width_us == 0 or MIN_PULSE_WIDTH_US <= pulse_width_us <= MAX_PULSE_WIDTH_US):
        out.append(f"{where}pulse_width_us={pulse_width_us} outside 0 or {MIN_PULSE_WIDTH_US}..{MAX_PULSE_WIDTH_US}")
    if not 0 <= current_ma < 1 << _CURRENT_BITS:
        out.append(f"{where}current_ma={current_ma} does not fit {_CURRENT_BITS} bits")
    elif device_limits and (current_ma > MAX_CURRENT_MA or current_ma % CURRENT_STEP_MA):
        out.append(f"{where}current_ma={current_ma} outside 0..{MAX_CURRENT_MA} in {CURRENT_STEP_MA} mA steps")
    return out


def _init_violations(init: ChannelListInit, device_limits: bool) -> list[str]:
    ranges = {
        "active_mask": (init.active_mask, _ALL_CHANNELS),
        "low_frequency_mask": (init.low_frequency_mask, _ALL_CHANNELS),
        "low_frequency_factor": (init.low_frequency_factor, MAX_LOW_FREQUENCY_FACTOR),
        "group_time_code": (init.group_time_code, MAX_GROUP_TIME_CODE),
        "main_time_code": (init.main_time_code, MAX_MAIN_TIME_CODE),
    }
    out = [f"{name}={value} outside 0..{top}" for name, (value, top) in ranges.items() if not 0 <= value <= top]
    if out or not device_limits:
        return out
    per_module = max(sum(1 for ch in init.active_channels if (ch - 1) // MODULE_SIZE == module) for module in range(2))
    if init.group_time_ms < SLOT_MS * per_module:
        out.append(f"group time {init.group_time_ms} ms < {SLOT_MS} ms * {per_module} channels in a module")
    if init.main_time_ms < init.group_time_ms + SLOT_MS:
        out.append(f"main time {init.main_time_ms} ms < group time {init.group_time_ms} ms + {SLOT_MS} ms")
    return out


def limit_violations(command: Command, *, device_limits: bool = True, init: ChannelListInit | None = None) -> list[str]:
    """Every way ``command`` breaks the protocol's field widths or, with ``device_limits``, the device's limits.

    Args:
        command: the command to check.
        device_limits: also check the device limits and timing rules, not only what fits the bit fields.
        init: the initialisation in force, to check an update's channel count and ``t1 >= pulses * t2 + 1.5 ms``.

    Returns:
        One sentence per violation; empty when the command is acceptable.
    """
    if isinstance(command, ChannelListInit):
        return _init_violations(command, device_limits)
    if isinstance(command, SinglePulse):
        out = [] if 1 <= command.channel <= CHANNELS else [f"channel={command.channel} outside 1..{CHANNELS}"]
        return out + _pulse_violations("", command.pulse_width_us, command.current_ma, device_limits)
    if isinstance(command, Stop):
        return []
    out = [] if len(command.pulses) <= CHANNELS else [f"{len(command.pulses)} pulses for {CHANNELS} channels"]
    for i, pulse in enumerate(command.pulses):
        top = PulseMode.TRIPLET if device_limits else (1 << _MODE_BITS) - 1
        if not 0 <= pulse.mode <= top:
            out.append(f"pulses[{i}].mode={pulse.mode} outside 0..{top}")
        out += _pulse_violations(f"pulses[{i}].", pulse.pulse_width_us, pulse.current_ma, device_limits)
    if init is not None and len(command.pulses) != len(init.active_channels):
        out.append(f"{len(command.pulses)} pulses for {len(init.active_channels)} initialised channels")
    if init is not None and device_limits and command.pulses:
        per_group = max(p.mode for p in command.pulses) + 1
        if init.main_time_ms < per_group * init.group_time_ms + SLOT_MS:
            out.append(f"main time {init.main_time_ms} ms < {per_group} * group time + {SLOT_MS} ms")
    return out


def encode(command: Command, *, device_limits: bool = True) -> bytes:
    """Bytes of one host command.

    Args:
        command: the command.
        device_limits: refuse values outside the device limits (the default); ``False`` only refuses values that do
            not fit the bit fields, for building out-of-range packets in tests and emulators.

    Raises:
        ValueError: naming each bad value.
    """
    problems = limit_violations(command, device_limits=device_limits)
    if problems:
        raise ValueError(f"{type(command).__name__}: " + "; ".join(problems))
    if isinstance(command, Stop):
        return bytes([STOP_BYTE])
    if isinstance(command, ChannelListInit):
        c = command
        values = [
            c.low_frequency_factor,
            c.active_mask,
            c.low_frequency_mask,
            0,
            c.group_time_code,
            c.main_time_code,
        ]
        return _pack(Ident.INIT, [sum(values) % 8, *values], _INIT_WIDTHS)
    if isinstance(command, SinglePulse):
        values = [command.channel - 1, 0, command.pulse_width_us, command.current_ma]
        return _pack(Ident.SINGLE_PULSE, [sum(values) % 32, *values], _SINGLE_PULSE_WIDTHS)
    values = [v for p in command.pulses for v in (int(p.mode), 0, p.pulse_width_us, p.current_ma)]
    return _pack(Ident.UPDATE, [sum(values) % 32, *values], _update_widths(len(command.pulses)))


def ident_of(header: int) -> Ident:
    """The ``Ident`` in a command's first byte (bits 6-5)."""
    return Ident(header >> 5 & 0b11)


def command_ident(command: Command) -> Ident:
    """The ``Ident`` of a command object."""
    if isinstance(command, ChannelListInit):
        return Ident.INIT
    if isinstance(command, ChannelListUpdate):
        return Ident.UPDATE
    return Ident.STOP if isinstance(command, Stop) else Ident.SINGLE_PULSE


def frame_length(ident: Ident, active_channels: int) -> int:
    """Bytes in a command with this ``ident``, given the number of channels initialised (for an update)."""
    return {Ident.INIT: 6, Ident.UPDATE: 1 + 3 * active_channels, Ident.STOP: 1, Ident.SINGLE_PULSE: 4}[ident]


def decode(data: bytes) -> Frame:
    """One whole command frame (``len(data)`` must be its ``frame_length``), as the device reads it."""
    ident = ident_of(data[0])
    if len(data) % 3 != 1 if ident is Ident.UPDATE else len(data) != frame_length(ident, 0):
        raise ValueError(f"{len(data)} bytes is not a whole {ident.name} frame")
    bad = DecodeError(ErrorReason.BAD_CHECKSUM, bytes(data), ident)
    if ident is Ident.STOP:
        return Stop() if data == bytes([STOP_BYTE]) else DecodeError(ErrorReason.MALFORMED, bytes(data), ident)
    if ident is Ident.INIT:
        chk, nf, active, lf, _, gt, mt = _unpack(data, _INIT_WIDTHS)
        init = ChannelListInit(active, lf, nf, gt, mt)
        return init if (nf + active + lf + gt + mt) % 8 == chk else bad
    if ident is Ident.SINGLE_PULSE:
        chk, ch, _, pw, current = _unpack(data, _SINGLE_PULSE_WIDTHS)
        return SinglePulse(ch + 1, pw, current) if (ch + pw + current) % 32 == chk else bad
    chk, *values = _unpack(data, _update_widths((len(data) - 1) // 3))
    pulses = tuple(ChannelPulse(values[i + 2], values[i + 3], values[i]) for i in range(0, len(values), 4))
    ok = sum(p.mode + p.pulse_width_us + p.current_ma for p in pulses) % 32 == chk
    return ChannelListUpdate(pulses) if ok else bad


class Decoder:
    """Incremental command decoder, as the device reads the host's byte stream.

    Bytes may arrive in any split. A byte with bit 7 set starts a frame; bytes with bit 7 clear outside a frame are
    skipped (counted in ``skipped_bytes``). An update's length follows from the last initialisation with a good
    checksum (``active_channel_count``, which an emulator may also set).
    """

    def __init__(self, active_channel_count: int | None = None) -> None:
        self.active_channel_count = active_channel_count
        self.skipped_bytes = 0
        self._buffer = bytearray()
        self._expected = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames completed by it, in order (commands or ``DecodeError``)."""
        frames: list[Frame] = []
        for byte in data:
            if byte & _FRAME_BIT:
                if self._buffer:
                    truncated = bytes(self._buffer)
                    frames.append(DecodeError(ErrorReason.TRUNCATED, truncated, ident_of(truncated[0])))
                self._start(byte, frames)
            elif self._buffer:
                self._buffer.append(byte)
            else:
                self.skipped_bytes += 1
                continue
            if self._buffer and len(self._buffer) == self._expected:
                frame = decode(bytes(self._buffer))
                self._buffer.clear()
                if isinstance(frame, ChannelListInit):
                    self.active_channel_count = len(frame.active_channels)
                frames.append(frame)
        return frames

    def _start(self, header: int, frames: list[Frame]) -> None:
        ident = ident_of(header)
        self._buffer = bytearray([header])
        if ident is Ident.UPDATE and self.active_channel_count is None:
            frames.append(DecodeError(ErrorReason.UPDATE_WITHOUT_INIT, bytes([header]), ident))
            self._buffer.clear()
            return
        self._expected = frame_length(ident, self.active_channel_count or 0)


def encode_ack(ident: Ident, ok: bool) -> bytes:
    """The device's one-byte ack: ``ident << 6 | ok`` (init OK 0x01, update OK 0x41, stop OK 0x81, pulse OK 0xC1)."""
    return bytes([int(ident) << 6 | int(ok)])


def device_reply(frame: Frame, init: ChannelListInit | None = None) -> bytes:
    """The ack a device sends for a decoded frame; ``b""`` for bytes it cannot attribute to a command.

    Args:
        frame: what ``Decoder.feed`` returned.
        init: the initialisation in force, to check an update against it.

    Returns:
        An OK ack for a command within the device limits; an error ack for a bad checksum, a cut-short frame or an
        out-of-range value.
    """
    if isinstance(frame, DecodeError):
        return b"" if frame.ident is None else encode_ack(frame.ident, ok=False)
    ident = command_ident(frame)
    if isinstance(frame, ChannelListUpdate) and init is None:
        return encode_ack(ident, ok=False)
    return encode_ack(ident, ok=not limit_violations(frame, init=init))


def decode_ack(byte: int) -> Ack | DecodeError:
    """One ack byte as the host reads it; bits 5-1 must be clear."""
    if byte & 0b0011_1110:
        return DecodeError(ErrorReason.NOT_AN_ACK, bytes([byte]))
    return Ack(Ident(byte >> 6), bool(byte & 1))


class AckDecoder:
    """Host side: each byte from the device is one ack; ``feed`` accepts any split, like ``Decoder``."""

    def feed(self, data: bytes) -> list[Ack | DecodeError]:
        """Decode every byte of ``data``."""
        return [decode_ack(byte) for byte in data]
