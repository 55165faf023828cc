"""The device model is the drivers' own: the same intensities give the same pulses from ``stimulus_pulses``, from
the driver's record and from the emulated device's output over a real pty, for both RehaStims and every
modulation."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.emulator.stimulator import PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.stim.current import DEVICES, CurrentRange
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.pulses import MODULATIONS, delivered_intensity, stimulus_pulses
from fesrl.stim.rehastim import make_stimulator

EMULATORS = {"rehastim1": ScienceMode1Device, "rehastim2": ScienceMode2Device}
CHANNELS = (1, 2)
RANGES = [CurrentRange(10.0, 40.0, 300), CurrentRange(6.0, 25.0, 400)]


@pytest.mark.parametrize("modulation", MODULATIONS)
@pytest.mark.parametrize("kind", list(EMULATORS))
def test_driver_emulator_and_device_model_agree(kind, modulation):
    rng = np.random.default_rng(7)
    requests = [rng.uniform(-0.2, 1.3, size=2) for _ in range(25)] + [np.array([np.nan, 0.015]),
                                                                        np.array([1.0, 0.02])]  # fmt: skip
    limits = StimulationLimits(max_slew_per_s=None)
    with PtyDeviceServer(EMULATORS[kind]()) as server:
        with make_stimulator(kind, port=server.device_path, channels=CHANNELS, current_ranges=RANGES,
                             limits=limits, modulation=modulation, timeout_s=0.1) as stim:  # fmt: skip
            stim.start()
            for request in requests:
                sent = stim.set_intensity(request)
                expected = stimulus_pulses(request, RANGES, DEVICES[kind], modulation, limits.off_below)
                assert sent.tolist() == expected.current_ma.tolist()
                assert stim.currents_ma.tolist() == expected.current_ma.tolist()
                assert stim.pulse_widths_us.tolist() == expected.pulse_width_us.tolist()
                assert stim.delivered_intensity.tolist() == delivered_intensity(expected, RANGES).tolist()
                outputs = [server.output()[channel - 1] for channel in CHANNELS]
                delivered = [(o.current_ma, o.pulse_width_us if o.active else 0) for o in outputs]
                assert delivered == list(zip(expected.current_ma.astype(int).tolist(),
                                             expected.pulse_width_us.astype(int).tolist(), strict=True))  # fmt: skip


@pytest.mark.slow  # real time: 2 s per device
@pytest.mark.parametrize("kind", list(EMULATORS))
def test_the_gate_shapes_once_and_the_driver_delivers_it_unchanged(kind):
    """A slew-limited gate's output at the control period reaches the device as the device model maps it: the
    driver's own slew check bounds it but does not reshape it (one gate)."""
    import time

    from fesrl.stim.limits import SafetyGate

    limits = StimulationLimits(max_slew_per_s=2.0)
    gate = SafetyGate(2, limits)
    rng = np.random.default_rng(3)
    with PtyDeviceServer(EMULATORS[kind]()) as server:
        with make_stimulator(kind, port=server.device_path, channels=CHANNELS, current_ranges=RANGES,
                             limits=limits, control_period_s=0.1, timeout_s=0.1) as stim:  # fmt: skip
            stim.start()
            start = time.monotonic()
            for k in range(20):
                shaped = gate.apply(rng.uniform(0.0, 1.0, size=2), 0.1)
                time.sleep(max(0.0, start + k * 0.1 - time.monotonic()))
                sent = stim.set_intensity(shaped, dt_s=0.1)
                expected = stimulus_pulses(shaped, RANGES, DEVICES[kind], "current", limits.off_below)
                assert stim.intensity.tolist() == shaped.tolist()
                assert sent.tolist() == expected.current_ma.tolist()
                assert [o.current_ma for o in server.output()[:2]] == expected.current_ma.astype(int).tolist()
