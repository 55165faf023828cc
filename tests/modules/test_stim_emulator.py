"""Device state machines on a fake clock: ack bytes, error acks, modes, the ScienceMode 2 Init repeat and watchdog."""

from __future__ import annotations

import pytest

from fesrl.emulator.stimulator import ChannelOutput, ScienceMode1Device, ScienceMode2Device
from fesrl.stim import sciencemode1 as sm1
from fesrl.stim import sciencemode2 as sm2
from fesrl.stim.sciencemode2_framing import STUFFED_BYTES, build_frame, crc8, stuff

# ScienceMode 1 ------------------------------------------------------------------------------------------------------

INIT_1_5 = sm1.ChannelListInit(sm1.channel_mask([1, 5]), main_time_code=38)  # 20 ms: 50 Hz
UPDATE_1_5 = sm1.ChannelListUpdate((sm1.ChannelPulse(200, 24), sm1.ChannelPulse(300, 40)))


def active(outputs: tuple[ChannelOutput, ...]) -> dict[int, tuple[int, int, float]]:
    return {o.channel: (o.current_ma, o.pulse_width_us, o.frequency_hz) for o in outputs if o.active}


def test_sm1_acks_each_command_with_its_reference_byte():
    device = ScienceMode1Device()
    assert device.feed(sm1.encode(INIT_1_5), 0.0) == b"\x01"
    assert device.feed(sm1.encode(UPDATE_1_5), 0.1) == b"\x41"
    assert device.feed(bytes.fromhex("E2 21 48 78"), 0.2) == b"\xc1"  # the reference's single pulse
    assert device.feed(sm1.encode(sm1.Stop()), 0.3) == b"\x81"
    names = [type(command).__name__ for _, command in device.history]
    assert names == ["ChannelListInit", "ChannelListUpdate", "SinglePulse", "Stop"]


def test_sm1_output_follows_update_and_stop():
    device = ScienceMode1Device()
    assert active(device.output(0.0)) == {}
    device.feed(sm1.encode(INIT_1_5) + sm1.encode(UPDATE_1_5), 0.0)
    outputs = device.output(0.0)
    assert len(outputs) == 8 and [o.channel for o in outputs] == list(range(1, 9))
    assert active(outputs) == {1: (24, 200, 50.0), 5: (40, 300, 50.0)}
    device.feed(sm1.encode(sm1.Stop()), 1.0)
    assert active(device.output(1.0)) == {}
    device.feed(sm1.encode(UPDATE_1_5), 2.0)  # the channel list survives a stop
    assert active(device.output(2.0)) == {1: (24, 200, 50.0), 5: (40, 300, 50.0)}


def test_sm1_has_no_watchdog():
    device = ScienceMode1Device()
    device.feed(sm1.encode(INIT_1_5) + sm1.encode(UPDATE_1_5), 0.0)
    assert device.tick(3600.0) == b""
    assert active(device.output(3600.0)) == {1: (24, 200, 50.0), 5: (40, 300, 50.0)}


def test_sm1_low_frequency_channel_and_doublet():
    init = sm1.ChannelListInit(0b11, low_frequency_mask=0b10, low_frequency_factor=1, group_time_code=3)
    device = ScienceMode1Device()
    update = sm1.ChannelListUpdate((sm1.ChannelPulse(100, 10, sm1.PulseMode.DOUBLET), sm1.ChannelPulse(100, 10)))
    assert device.feed(sm1.encode(init) + sm1.encode(update), 0.0) == b"\x01\x41"
    first, second = device.output(0.0)[:2]
    assert (first.frequency_hz, first.pulses_per_group) == (50.0, 2)
    assert (second.frequency_hz, second.pulses_per_group) == (25.0, 1)


def test_sm1_error_acks_leave_the_state_alone():
    device = ScienceMode1Device()
    assert device.feed(sm1.encode(UPDATE_1_5)[:1], 0.0) == b"\x40"  # update before any init
    bad_checksum = bytearray(sm1.encode(INIT_1_5))
    bad_checksum[0] ^= 0b0000_0100
    assert device.feed(bytes(bad_checksum), 0.0) == b"\x00"
    assert device.init is None
    device.feed(sm1.encode(INIT_1_5), 0.0)
    odd_current = sm1.ChannelListUpdate((sm1.ChannelPulse(200, 25), sm1.ChannelPulse(200, 24)))
    too_high = sm1.ChannelListUpdate((sm1.ChannelPulse(200, 127), sm1.ChannelPulse(200, 24)))
    for update in (odd_current, too_high):
        assert device.feed(sm1.encode(update, device_limits=False), 1.0) == b"\x40"
    assert not device.stimulating and active(device.output(1.0)) == {}


def test_sm1_rejected_init_does_not_change_how_updates_are_split():
    device = ScienceMode1Device()
    device.feed(sm1.encode(INIT_1_5), 0.0)
    too_fast = sm1.ChannelListInit(0xFF, group_time_code=0, main_time_code=38)  # 4 channels a module need t2 >= 6 ms
    stream = sm1.encode(too_fast, device_limits=False) + sm1.encode(UPDATE_1_5)
    assert device.feed(stream, 0.0) == b"\x00\x41"  # the update still has 2 channels, as the init in force says
    assert active(device.output(0.0))[5] == (40, 300, 50.0)


def test_sm1_accepts_any_split():
    device = ScienceMode1Device()
    stream = sm1.encode(INIT_1_5) + sm1.encode(UPDATE_1_5) + sm1.encode(sm1.Stop())
    replies = b"".join(device.feed(stream[i : i + 1], 0.0) for i in range(len(stream)))
    assert replies == b"\x01\x41\x81"


# ScienceMode 2 ------------------------------------------------------------------------------------------------------

INIT_CLM = sm2.InitChannelListMode(active_mask=0b101, main_interval_code=38)
START = sm2.StartChannelListMode((sm2.ChannelPulse(200, 25), sm2.ChannelPulse(300, 40)))


def decode(data: bytes) -> list[sm2.Packet | sm2.PacketError]:
    return sm2.Decoder().feed(data)


def answer(device: ScienceMode2Device, message: sm2.Message, number: int, now_s: float) -> sm2.Packet:
    (reply,) = decode(device.feed(sm2.encode(message, number), now_s))
    assert isinstance(reply, sm2.Packet) and reply.number == number  # the device echoes the packet number
    return reply


def handshaken(now_s: float = 0.0) -> ScienceMode2Device:
    device = ScienceMode2Device()
    device.tick(now_s)
    assert device.feed(sm2.encode(sm2.Ack(sm2.Command.INIT_ACK), 0), now_s) == b""
    return device


def test_sm2_sends_init_every_500_ms_until_acked():
    device = ScienceMode2Device(version=1)
    first = decode(device.tick(0.0))
    assert [p.message for p in first] == [sm2.Init(1)]
    assert device.tick(0.3) == device.tick(0.499) == b""
    second = decode(device.tick(0.5))
    assert [p.message for p in second] == [sm2.Init(1)] and second[0].number == first[0].number + 1
    assert device.tick(1.01) != b""
    device.feed(sm2.encode(sm2.Ack(sm2.Command.INIT_ACK), second[0].number), 1.2)
    assert device.handshake_done
    assert all(device.tick(t) == b"" for t in (1.5, 2.0, 2.5, 10.0))


def test_sm2_handshake_and_channel_list():
    device = ScienceMode2Device()
    assert answer(device, INIT_CLM, 3, 0.0).message == sm2.Ack(sm2.Command(31), sm2.Result.WRONG_MODE)  # no InitAck
    device = handshaken()
    assert answer(device, sm2.GetStimulationMode(), 4, 0.0).message == sm2.GetStimulationModeAck(0, 0)
    assert answer(device, START, 5, 0.0).message == sm2.Ack(sm2.Command(33), sm2.Result.WRONG_MODE)  # not initialised
    assert answer(device, INIT_CLM, 6, 0.0).message == sm2.Ack(sm2.Command(31), sm2.Result.OK)
    assert answer(device, START, 7, 0.1).message == sm2.Ack(sm2.Command(33), sm2.Result.OK)
    assert active(device.output(0.1)) == {1: (25, 200, 50.0), 3: (40, 300, 50.0)}
    assert answer(device, sm2.GetStimulationMode(), 8, 0.2).message == sm2.GetStimulationModeAck(0, 2)
    assert answer(device, INIT_CLM, 9, 0.2).message.result == sm2.Result.WRONG_MODE  # not while started
    assert answer(device, sm2.StopChannelListMode(), 10, 0.3).message == sm2.Ack(sm2.Command(35), sm2.Result.OK)
    assert active(device.output(0.3)) == {} and device.mode is sm2.StimulationMode.START
    assert answer(device, START, 11, 0.4).message.result == sm2.Result.WRONG_MODE  # a stop needs a new init


def test_sm2_parameter_errors():
    device = handshaken()
    answer(device, INIT_CLM, 1, 0.0)
    too_much = build_frame(bytes([2, 32, 0, 0, 200, 131, 0, 0, 200, 10]))  # 131 mA on the first channel
    (reply,) = decode(device.feed(too_much, 0.0))
    assert reply.number == 2 and reply.message == sm2.Ack(sm2.Command(33), sm2.Result.PARAMETER_ERROR)
    one_channel = sm2.StartChannelListMode((sm2.ChannelPulse(200, 20),))  # two are initialised
    assert answer(device, one_channel, 3, 0.0).message.result == sm2.Result.PARAMETER_ERROR
    short_init = build_frame(bytes([4, 30, 0, 1, 0]))  # InitChannelListMode needs 7 data bytes
    assert decode(device.feed(short_init, 0.0))[0].message.result == sm2.Result.PARAMETER_ERROR
    assert active(device.output(0.0)) == {}


def test_sm2_unknown_command_and_device_messages_from_the_host():
    device = handshaken()
    (reply,) = decode(device.feed(build_frame(bytes([9, 99])), 0.0))
    assert (reply.number, reply.message) == (9, sm2.UnknownCommand())
    assert answer(device, sm2.Init(1), 10, 0.0).message == sm2.UnknownCommand()
    assert device.feed(sm2.encode(sm2.Watchdog(), 11), 0.0) == b""  # a watchdog has no answer


def test_sm2_bad_crc_gets_a_transfer_error():
    device = handshaken()
    wire = bytearray(sm2.encode(INIT_CLM, 5))
    wire[-2] ^= 0x01  # the execution byte: now CRC and payload differ
    (reply,) = decode(device.feed(bytes(wire), 0.0))
    assert reply.number == 5 and reply.message == sm2.Ack(sm2.Command(31), sm2.Result.TRANSFER_ERROR)
    assert device.mode is sm2.StimulationMode.START


def test_sm2_accepts_what_pysciencemode_sends():
    device = handshaken()
    in_place = bytes([6, 0x0A ^ 0x55])  # GetStimulationMode's id XORed in place, not stuffed
    body = stuff(in_place)
    wire = bytes([0xF0, 0x81, crc8(body) ^ 0x55, 0x81, len(body) ^ 0x55]) + body + b"\x0f"
    (reply,) = decode(device.feed(wire, 0.0))
    assert reply.number == 6 and isinstance(reply.message, sm2.GetStimulationModeAck)
    answer(device, INIT_CLM, 7, 0.0)
    body = stuff(bytes([8, 32, 0, 0, 200, 10, 0, 0, 200, 10]), STUFFED_BYTES | {0x0A})  # 10 mA = 0x0A stuffed too
    assert body.count(0x81) == 2
    wire = bytes([0xF0, 0x81, crc8(body) ^ 0x55, 0x81, len(body) ^ 0x55]) + body + b"\x0f"
    (reply,) = decode(device.feed(wire, 0.0))
    assert reply.message == sm2.Ack(sm2.Command(33), sm2.Result.OK)
    assert active(device.output(0.0)) == {1: (10, 200, 50.0), 3: (10, 200, 50.0)}


def test_sm2_watchdog_stops_1200_ms_after_the_last_valid_packet():
    device = handshaken(10.0)
    answer(device, INIT_CLM, 1, 10.0)
    answer(device, START, 2, 10.0)
    for i, now_s in enumerate((10.5, 11.0, 11.5, 12.0, 12.5, 13.0), start=3):  # keep-alive every 500 ms: 3 s
        assert device.feed(sm2.encode(sm2.Watchdog(), i), now_s) == b""
        assert active(device.output(now_s + 0.49))
    bad_crc = bytearray(sm2.encode(sm2.Watchdog(), 9))
    bad_crc[2] ^= 0x01
    assert device.feed(b"\x00\x12" + bytes(bad_crc), 13.5) == b""  # garbage is not a valid packet
    assert active(device.output(14.199))
    assert device.tick(14.2) == b""
    assert active(device.output(14.2)) == {} and device.watchdog_expiries == 1
    assert device.mode is sm2.StimulationMode.START and device.handshake_done
    assert answer(device, START, 10, 14.3).message.result == sm2.Result.WRONG_MODE  # the mode was reset


def test_sm2_watchdog_also_acts_in_output_and_feed():
    device = handshaken()
    answer(device, INIT_CLM, 1, 0.0)
    answer(device, START, 2, 0.0)
    assert active(device.output(1.25)) == {}  # no tick in between: output itself applies the watchdog
    device = handshaken()
    answer(device, INIT_CLM, 1, 0.0)
    answer(device, START, 2, 0.0)
    assert answer(device, START, 3, 1.3).message.result == sm2.Result.WRONG_MODE  # too late: already stopped


@pytest.mark.parametrize("code", list(sm2.StimulationErrorCode))
def test_sm2_fault_stops_and_reports(code):
    device = handshaken()
    answer(device, INIT_CLM, 1, 0.0)
    answer(device, START, 2, 0.0)
    (packet,) = decode(device.fault(code, 0.5))
    assert packet.message == sm2.StimulationError(code)
    assert active(device.output(0.5)) == {}


def test_sm2_single_pulse_only_outside_channel_list_mode():
    device = handshaken()
    assert answer(device, sm2.SinglePulse(2, 200, 20), 1, 0.0).message == sm2.Ack(sm2.Command(37), sm2.Result.OK)
    answer(device, INIT_CLM, 2, 0.0)
    assert answer(device, sm2.SinglePulse(2, 200, 20), 3, 0.0).message.result == sm2.Result.WRONG_MODE
