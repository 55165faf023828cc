"""RehaStim 2 "ScienceMode2" codec: typed packets to bytes and back (docs/reference/sciencemode.md, "ScienceMode 2").

Framing, stuffing and CRC live in ``sciencemode2_framing``; here are the commands, their payloads and limits.
Every packet carries a packet number: the host increments it, the device echoes it in its answer. Both sides are
covered: ``encode`` builds what the host or the device sends and ``Decoder`` reads either direction's stream, so
the emulator and the host backend share one codec.

The device stops stimulation when it sees no valid packet for ``WATCHDOG_TIMEOUT_MS``: the host sends ``Watchdog``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from fesrl.stim.sciencemode2_framing import FrameDecoder, FrameError, FrameErrorReason, RawFrame, build_frame

BAUD_RATE = 460800
"""8 data bits, even parity, 1 stop bit, no flow control (reference, "ScienceMode 2")."""
WATCHDOG_TIMEOUT_MS = 1200
"""With no valid packet for this long the device stops and resets its mode (reference, "Watchdog")."""
INIT_PERIOD_MS = 500
"""The device sends ``Init`` this often until the host answers ``InitAck``."""
MAX_RESPONSE_MS = 100
CHANNELS = 8
MAX_CURRENT_MA = 130
"""StartChannelListMode current range 0-130 mA (reference, command 32)."""
MIN_PULSE_WIDTH_US = 20
"""The device raises pulse widths under 20 us to 20 us (pysciencemode ``rehastim2.py``, citing the protocol)."""
MAX_PULSE_WIDTH_US = 500
MAX_LOW_FREQUENCY_FACTOR = 7
MAX_INTER_PULSE_CODE = 255
"""Inter-pulse interval ``t2 = code * 0.5 + 1.5`` ms, one byte."""
MAX_MAIN_INTERVAL_CODE = 2048
"""Main interval ``t1 = code * 0.5 + 1`` ms, 0 = one-shot; 2048 gives 1025 ms (pysciencemode ``rehastim2.py``)."""
MIN_MAIN_INTERVAL_CODE = 14
"""8 ms, the shortest main interval of the current firmware (pysciencemode, citing protocol section 4.3)."""
TIME_STEP_MS = 0.5
MAX_DATA_BYTES = 120
"""Data bytes that always fit the 1-byte LEN once stuffed (2 bytes each at worst, plus number and command)."""


class Command(enum.IntEnum):
    """Command ids (reference, "Commands"); an ack is its command + 1."""

    INIT = 1
    INIT_ACK = 2
    UNKNOWN_COMMAND = 3
    WATCHDOG = 4
    GET_STIMULATION_MODE = 10
    GET_STIMULATION_MODE_ACK = 11
    INIT_CHANNEL_LIST_MODE = 30
    INIT_CHANNEL_LIST_MODE_ACK = 31
    START_CHANNEL_LIST_MODE = 32
    START_CHANNEL_LIST_MODE_ACK = 33
    STOP_CHANNEL_LIST_MODE = 34
    STOP_CHANNEL_LIST_MODE_ACK = 35
    SINGLE_PULSE = 36
    SINGLE_PULSE_ACK = 37
    STIMULATION_ERROR = 38


class Result(enum.IntEnum):
    """Result byte of an ack, a signed 8-bit value."""

    OK = 0
    TRANSFER_ERROR = -1
    PARAMETER_ERROR = -2
    WRONG_MODE = -3
    BUSY = -8


class StimulationMode(enum.IntEnum):
    """Answer to GetStimulationMode."""

    START = 0
    INITIALISED = 1
    STARTED = 2


class StimulationErrorCode(enum.IntEnum):
    """Why the device stopped on its own (command 38)."""

    EMERGENCY_SWITCH = -1
    ELECTRODE_ERROR = -2
    MODULE_ERROR = -3


class PulseMode(enum.IntEnum):
    """Pulses per channel per main interval."""

    SINGLE = 0
    DOUBLET = 1
    TRIPLET = 2


class ExecutionMode(enum.IntEnum):
    """InitChannelListMode execution: fixed timing or fast (update as soon as received)."""

    FIXED = 0
    FAST = 1


@dataclass(frozen=True)
class Init:
    """Device to host every 500 ms until answered: the protocol ``version``."""

    version: int = 1


@dataclass(frozen=True)
class Ack:
    """A plain ack: ``command`` is the ack id (INIT_ACK, or 31/33/35/37), ``result`` a ``Result`` value."""

    command: Command
    result: int = Result.OK


@dataclass(frozen=True)
class UnknownCommand:
    """Device to host when a command id is unknown; the reference gives no payload, so ``data`` is kept raw."""

    data: bytes = b""


@dataclass(frozen=True)
class Watchdog:
    """Host to device, keeps stimulation alive (no payload)."""


@dataclass(frozen=True)
class GetStimulationMode:
    """Host to device: ask for the ``StimulationMode``."""


@dataclass(frozen=True)
class GetStimulationModeAck:
    """Device to host: ``result`` and the current ``StimulationMode``."""

    result: int
    mode: int


@dataclass(frozen=True)
class InitChannelListMode:
    """Channel List Mode initialisation (command 30). Fields are the wire codes.

    Attributes:
        active_mask: active channels, bit 0 = channel 1.
        low_frequency_mask: channels stimulated only every ``low_frequency_factor + 1``-th main interval.
        low_frequency_factor: 0-7.
        inter_pulse_code: ``t2 = code * 0.5 + 1.5`` ms between the pulses of a doublet or triplet.
        main_interval_code: ``t1 = code * 0.5 + 1`` ms between pulse groups (38 gives 20 ms, 50 Hz); 0 one-shot.
        execution: ``ExecutionMode``.
    """

    active_mask: int
    low_frequency_mask: int = 0
    low_frequency_factor: int = 0
    inter_pulse_code: int = 1
    main_interval_code: int = 38
    execution: int = ExecutionMode.FIXED


@dataclass(frozen=True)
class ChannelPulse:
    """One active channel's setting: ``mode`` (``PulseMode``), pulse width in us, current in mA."""

    pulse_width_us: int
    current_ma: int
    mode: int = PulseMode.SINGLE


@dataclass(frozen=True)
class StartChannelListMode:
    """Start or update stimulation (command 32): one ``ChannelPulse`` per active channel, ascending order."""

    pulses: tuple[ChannelPulse, ...]


@dataclass(frozen=True)
class StopChannelListMode:
    """Stop stimulation (command 34, no payload)."""


@dataclass(frozen=True)
class SinglePulse:
    """One pulse (command 36): ``channel`` 1-8 (sent as 0-7), pulse width in us, current in mA."""

    channel: int
    pulse_width_us: int
    current_ma: int


@dataclass(frozen=True)
class StimulationError:
    """Device to host: the device stopped; ``code`` is a ``StimulationErrorCode`` value."""

    code: int


StimulationCommand = InitChannelListMode | StartChannelListMode | StopChannelListMode | SinglePulse
HostMessage = Ack | Watchdog | GetStimulationMode | StimulationCommand
"""What the host sends (its ``Ack`` is the InitAck)."""
DeviceMessage = Init | Ack | UnknownCommand | GetStimulationModeAck | StimulationError
"""What the device sends."""
Message = HostMessage | DeviceMessage
_EMPTY: dict[type, Command] = {
    Watchdog: Command.WATCHDOG,
    GetStimulationMode: Command.GET_STIMULATION_MODE,
    StopChannelListMode: Command.STOP_CHANNEL_LIST_MODE,
}
"""Messages without data."""
_ACKS = frozenset({Command.INIT_ACK, *(Command(c) for c in (31, 33, 35, 37))})
_IN_PLACE_XOR = {0x0A ^ 0x55: Command.GET_STIMULATION_MODE}
"""pysciencemode XORs a command id in {F0, 0F, 81, 55, 0A} with 55 in place: only GetStimulationMode is one."""


@dataclass(frozen=True)
class Packet:
    """A decoded packet: its packet ``number`` (0-255), the ``message`` and the bytes as received."""

    number: int
    message: Message
    wire: bytes = field(default=b"", compare=False)


class PacketErrorReason(enum.Enum):
    """Why a frame with a good CRC still did not decode."""

    UNKNOWN_COMMAND = "unknown command id"
    BAD_PAYLOAD = "payload length or value does not fit the command"


@dataclass(frozen=True)
class PacketError:
    """A rejected frame: ``reason`` is a framing or payload reason; ``number`` and ``command`` when readable."""

    reason: FrameErrorReason | PacketErrorReason
    wire: bytes
    number: int | None = None
    command: int | None = None


def _signed(byte: int) -> int:
    return byte - 0x100 if byte & 0x80 else byte


def _pulse_violations(where: str, pulse_width_us: int, current_ma: int) -> list[str]:
    out = []
    if not 0 <= current_ma <= MAX_CURRENT_MA:
        out.append(f"{where}current_ma={current_ma} outside 0..{MAX_CURRENT_MA}")
    if not (MIN_PULSE_WIDTH_US <= pulse_width_us <= MAX_PULSE_WIDTH_US or (pulse_width_us == 0 == current_ma)):
        out.append(
            f"{where}pulse_width_us={pulse_width_us} outside {MIN_PULSE_WIDTH_US}..{MAX_PULSE_WIDTH_US}"
            " (0 only with current 0: the device raises it to 20 us)"
        )
    return out


_RANGES: dict[type, tuple[tuple[str, int, int], ...]] = {
    Init: (("version", 0, 0xFF),),
    Ack: (("result", -128, 127),),
    GetStimulationModeAck: (("result", -128, 127), ("mode", 0, 0xFF)),
    StimulationError: (("code", -128, 127),),
    SinglePulse: (("channel", 1, CHANNELS),),
    InitChannelListMode: (
        ("active_mask", 1, 0xFF),
        ("low_frequency_mask", 0, 0xFF),
        ("low_frequency_factor", 0, MAX_LOW_FREQUENCY_FACTOR),
        ("inter_pulse_code", 0, MAX_INTER_PULSE_CODE),
        ("execution", 0, ExecutionMode.FAST),
    ),
}
"""Inclusive range of each field that is one (signed or unsigned) byte on the wire."""


def limit_violations(message: Message) -> list[str]:
    """Every value of ``message`` outside the protocol's limits, one sentence each (empty when acceptable)."""
    out = [
        f"{name}={getattr(message, name)} outside {lo}..{hi}"
        for name, lo, hi in _RANGES.get(type(message), ())
        if not lo <= getattr(message, name) <= hi
    ]
    if isinstance(message, SinglePulse):
        out += _pulse_violations("", message.pulse_width_us, message.current_ma)
    elif isinstance(message, StartChannelListMode):
        if not 1 <= len(message.pulses) <= CHANNELS:
            out.append(f"{len(message.pulses)} pulses, not 1..{CHANNELS}")
        for i, p in enumerate(message.pulses):
            if p.mode not in tuple(PulseMode):
                out.append(f"pulses[{i}].mode={p.mode} not a PulseMode")
            out += _pulse_violations(f"pulses[{i}].", p.pulse_width_us, p.current_ma)
    elif isinstance(message, InitChannelListMode):
        code = message.main_interval_code
        if not (code == 0 or MIN_MAIN_INTERVAL_CODE <= code <= MAX_MAIN_INTERVAL_CODE):
            out.append(f"main_interval_code={code} outside 0 or {MIN_MAIN_INTERVAL_CODE}..{MAX_MAIN_INTERVAL_CODE}")
    elif isinstance(message, Ack) and message.command not in _ACKS:
        out.append(f"command={message.command} is not a plain ack")
    elif isinstance(message, UnknownCommand) and len(message.data) > MAX_DATA_BYTES:
        out.append(f"{len(message.data)} data bytes, more than {MAX_DATA_BYTES}")
    return out


def _payload(message: Message) -> tuple[Command, list[int]]:
    """Command id and unstuffed data bytes of ``message``."""
    if type(message) in _EMPTY:
        return _EMPTY[type(message)], []
    if isinstance(message, Init):
        return Command.INIT, [message.version]
    if isinstance(message, Ack):
        return message.command, [message.result & 0xFF]
    if isinstance(message, UnknownCommand):
        return Command.UNKNOWN_COMMAND, list(message.data)
    if isinstance(message, GetStimulationModeAck):
        return Command.GET_STIMULATION_MODE_ACK, [message.result & 0xFF, message.mode]
    if isinstance(message, StimulationError):
        return Command.STIMULATION_ERROR, [message.code & 0xFF]
    if isinstance(message, InitChannelListMode):
        m = message
        msb, lsb = divmod(m.main_interval_code, 0x100)
        data = [m.low_frequency_factor, m.active_mask, m.low_frequency_mask, m.inter_pulse_code, msb, lsb]
        return Command.INIT_CHANNEL_LIST_MODE, [*data, m.execution]
    if isinstance(message, SinglePulse):
        msb, lsb = divmod(message.pulse_width_us, 0x100)
        return Command.SINGLE_PULSE, [message.channel - 1, msb, lsb, message.current_ma]
    data = [b for p in message.pulses for b in (p.mode, *divmod(p.pulse_width_us, 0x100), p.current_ma)]
    return Command.START_CHANNEL_LIST_MODE, data


def encode(message: Message, number: int) -> bytes:
    """Wire bytes of ``message`` as packet ``number`` (0-255).

    Raises:
        ValueError: naming each value outside the protocol's limits (the safety gate clamps before this).
    """
    problems = limit_violations(message)
    if not 0 <= number <= 0xFF:
        problems.insert(0, f"packet number={number} outside 0..255")
    if problems:
        raise ValueError(f"{type(message).__name__}: " + "; ".join(problems))
    command, data = _payload(message)
    return build_frame(bytes([number, command, *data]))


def ack_for(command: int, result: int = Result.OK) -> Ack:
    """The plain ack a device sends for ``command`` (30, 34, ...): command + 1 with ``result``."""
    return Ack(Command(command + 1), result)


def decode_payload(payload: bytes, *, accept_in_place_xor: bool = True) -> tuple[int, Message] | PacketErrorReason:
    """Packet number and message of an unstuffed payload, or why it does not decode.

    Args:
        payload: packet number, command id, data; at least 2 bytes.
        accept_in_place_xor: read command byte ``5F`` as GetStimulationMode, as ``pysciencemode`` sends it.
    """
    number, raw_command, data = payload[0], payload[1], payload[2:]
    try:
        command = Command(raw_command)
    except ValueError:
        if not (accept_in_place_xor and raw_command in _IN_PLACE_XOR):
            return PacketErrorReason.UNKNOWN_COMMAND
        command = _IN_PLACE_XOR[raw_command]
    message = _message(command, data)
    return PacketErrorReason.BAD_PAYLOAD if message is None else (number, message)


def _message(command: Command, data: bytes) -> Message | None:
    n = len(data)
    for cls, cmd in _EMPTY.items():
        if command is cmd:
            return cls() if n == 0 else None
    if command is Command.UNKNOWN_COMMAND:
        return UnknownCommand(bytes(data))
    if command in _ACKS:
        return Ack(command, _signed(data[0])) if n == 1 else None
    if command is Command.INIT:
        return Init(data[0]) if n == 1 else None
    if command is Command.GET_STIMULATION_MODE_ACK:
        return GetStimulationModeAck(_signed(data[0]), data[1]) if n == 2 else None
    if command is Command.STIMULATION_ERROR:
        return StimulationError(_signed(data[0])) if n == 1 else None
    if command is Command.INIT_CHANNEL_LIST_MODE:
        if n != 7:
            return None
        lf_factor, active, lf_mask, ipi, msb, lsb, execution = data
        return InitChannelListMode(active, lf_mask, lf_factor, ipi, msb << 8 | lsb, execution)
    if command is Command.SINGLE_PULSE:
        return SinglePulse(data[0] + 1, data[1] << 8 | data[2], data[3]) if n == 4 else None
    if n == 0 or n % 4:
        return None
    pulses = (ChannelPulse(data[i + 1] << 8 | data[i + 2], data[i + 3], data[i]) for i in range(0, n, 4))
    return StartChannelListMode(tuple(pulses))


class Decoder:
    """Incremental decoder for either direction: ``feed`` bytes in any split, get packets and rejections.

    A bad CRC, length or payload gives a ``PacketError`` and decoding goes on with the next start byte; no input
    raises. ``accept_in_place_xor`` is passed to ``decode_payload``.
    """

    def __init__(self, *, accept_in_place_xor: bool = True) -> None:
        self.accept_in_place_xor = accept_in_place_xor
        self._frames = FrameDecoder()

    @property
    def skipped_bytes(self) -> int:
        """Bytes outside any frame so far."""
        return self._frames.skipped_bytes

    def feed(self, data: bytes) -> list[Packet | PacketError]:
        """Consume ``data``; return the packets and errors it completed, in order."""
        out: list[Packet | PacketError] = []
        for frame in self._frames.feed(data):
            out.append(self._decode(frame))
        return out

    def _decode(self, frame: RawFrame | FrameError) -> Packet | PacketError:
        if isinstance(frame, FrameError):
            return PacketError(frame.reason, frame.wire)
        decoded = decode_payload(frame.payload, accept_in_place_xor=self.accept_in_place_xor)
        if isinstance(decoded, PacketErrorReason):
            return PacketError(decoded, frame.wire, frame.payload[0], frame.payload[1])
        return Packet(decoded[0], decoded[1], frame.wire)


def device_result(message: Message) -> Result:
    """The result a device answers a host command with: OK, or PARAMETER_ERROR for a value out of range."""
    return Result.PARAMETER_ERROR if limit_violations(message) else Result.OK
