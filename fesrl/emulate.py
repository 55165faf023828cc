"""An emulated person behind emulated devices: a RehaStim (ScienceMode 1 or 2) and two BNO055 IMUs on ptys.

The stimulator's output (current, pulse width per channel) drives the simulated vertical arm in real time; the arm's
elbow angle moves the two sensors' orientations, which the BNO055 emulators serve. A client cannot tell it from
hardware at the byte level: ``fesrl train scenario=real`` runs against it unchanged.

The person (``PersonConfig``) differs from the default model in strength, motor threshold, saturation current
and fatigue rate, so identification has something to find. How current becomes recruitment (an assumption, stated
so it can be questioned): recruitment grows linearly with pulse charge ``current * pulse_width`` between the
person's threshold and saturation charges, measured at ``reference_pulse_width_us``; the pulse frequency does not
change force (the arm is stimulated at fused-tetanus rates, 30-50 Hz).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from fesrl.physiology.recruitment import Recruitment
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import nominal_person
from fesrl.plants.realtime import FixedRateClock
from fesrl.sensors.elbow_angle import quat_from_axis_angle
from fesrl.sensors.emulated import ArmPose, Bno055Emulator, PtyBno055Server
from fesrl.stim.emulator import ChannelOutput, PtyDeviceServer, ScienceMode1Device, ScienceMode2Device

PROTOCOLS = ("rehastim1", "rehastim2")
ARM_TIMESTEP_S = 0.002
"""MuJoCo timestep of ``myoelbow_1dof6muscles`` as shipped, in s."""


@dataclass(frozen=True)
class PersonConfig:
    """The emulated volunteer.

    Attributes:
        strength: multiplies the nominal person's reachable fraction: 1 is the default simulated arm.
        threshold_ma: motor threshold, the current where recruitment starts, in mA at the reference pulse width.
        saturation_ma: current of full recruitment, in mA at the reference pulse width.
        reference_pulse_width_us: pulse width at which the two currents above hold, in us.
        fatigue_rate: multiplies the speed of Riener fatigue (1: the nominal person's time constant).
        channel: the stimulator channel (1-8) whose electrodes sit on the biceps.
        step_s: real-time simulation step, in s: a multiple of the arm model's 2 ms timestep.
        upper_arm_tilt_deg: the upper-arm sensor's mounting, a rotation about its x axis, in deg.
        forearm_misalignment_deg: the forearm sensor's mounting error, a rotation about its x axis, in deg.
    """

    strength: float = 1.0
    threshold_ma: float = 14.0
    saturation_ma: float = 40.0
    reference_pulse_width_us: float = 300.0
    fatigue_rate: float = 1.0
    channel: int = 1
    step_s: float = 0.004
    upper_arm_tilt_deg: float = 12.0
    forearm_misalignment_deg: float = 3.0

    def __post_init__(self) -> None:
        if not 0.0 < self.strength * nominal_person().arm.reachable_fraction <= 1.0:
            raise ValueError(f"strength {self.strength} gives a recruitable fraction outside (0, 1]")
        if not 0.0 <= self.threshold_ma < self.saturation_ma:
            raise ValueError(f"need 0 <= threshold_ma < saturation_ma, got {self.threshold_ma}, {self.saturation_ma}")
        if not (self.reference_pulse_width_us > 0 and self.fatigue_rate > 0):
            raise ValueError("reference_pulse_width_us and fatigue_rate must be > 0")
        steps = self.step_s / ARM_TIMESTEP_S
        if not (0 < self.step_s <= 0.02 and abs(steps - round(steps)) < 1e-9):
            raise ValueError(f"step_s must be a multiple of {ARM_TIMESTEP_S} s up to 0.02 s, got {self.step_s}")
        if not 1 <= self.channel <= 8:
            raise ValueError(f"channel must be 1-8, got {self.channel}")


def recruitment_drive(output: ChannelOutput, person: PersonConfig) -> float:
    """Normalised recruitment in [0, 1] that a channel's output gives this person (pure; see the module doc)."""
    if not output.active:
        return 0.0
    charge = output.current_ma * output.pulse_width_us / person.reference_pulse_width_us  # mA at the reference
    return float(np.clip((charge - person.threshold_ma) / (person.saturation_ma - person.threshold_ma), 0.0, 1.0))


def person_plant(person: PersonConfig) -> ArmPlant:
    """The vertical arm as this person: recruitment is already in drive units, so its curve is the identity."""
    nominal = nominal_person()
    riener = nominal.fatigue.riener
    body = replace(
        nominal,
        name="emulated",
        fatigue=replace(nominal.fatigue, riener=replace(riener, t_fat_s=riener.t_fat_s / person.fatigue_rate)),
        arm=replace(
            nominal.arm,
            recruitment=Recruitment(threshold=0.0, saturation=1.0, shape="linear"),
            reachable_fraction=nominal.arm.reachable_fraction * person.strength,
        ),
    )
    return ArmPlant("vertical", body)


class EmulatedPerson:
    """The person, the stimulator and the IMUs, all running in background threads until ``close()``.

    Args:
        protocol: ``rehastim1`` (ScienceMode 1) or ``rehastim2`` (ScienceMode 2, with its 1200 ms watchdog).
        person: the volunteer.
        on_event: called with one line of text for every stimulation on/off change (from the simulation thread).

    Attributes:
        stimulator_path, upper_arm_path, forearm_path: the three pty paths for the clients.
        rest_angle_deg: the unstimulated elbow angle, what a goniometer would read before the session.
    """

    def __init__(
        self, protocol: str, person: PersonConfig | None = None, on_event: Callable[[str], None] | None = None
    ) -> None:
        if protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
        self.person = person or PersonConfig()
        self.on_event = on_event
        self.plant = person_plant(self.person)
        self.rest_angle_deg = float(self.plant.reset(np.random.default_rng(0), randomize=False).values[0])
        tilt = quat_from_axis_angle((1.0, 0.0, 0.0), math.radians(self.person.upper_arm_tilt_deg))
        mount = quat_from_axis_angle((1.0, 0.0, 0.0), math.radians(self.person.forearm_misalignment_deg))
        self.pose = ArmPose(self.rest_angle_deg, upper_arm_q=tilt, forearm_mount_q=mount)
        self._lock = threading.Lock()
        self._drive = 0.0
        self.stimulation_on_s: float | None = None
        self.stimulation_off_s: float | None = None
        device = ScienceMode1Device() if protocol == "rehastim1" else ScienceMode2Device()
        self._closing = threading.Event()
        self.stimulator = PtyDeviceServer(device)
        self.upper_arm = PtyBno055Server(Bno055Emulator(self.pose.upper_orientation))
        self.forearm = PtyBno055Server(Bno055Emulator(self.pose.forearm_orientation))
        self.stimulator_path = self.stimulator.device_path
        self.upper_arm_path, self.forearm_path = self.upper_arm.device_path, self.forearm.device_path
        self._thread = threading.Thread(target=self._simulate, name="emulated person", daemon=True)
        self._thread.start()

    @property
    def angle_deg(self) -> float:
        return self.pose.angle_deg

    @property
    def drive(self) -> float:
        """Current recruitment drive in [0, 1]."""
        with self._lock:
            return self._drive

    def client_overrides(self) -> str:
        """Command-line overrides that point ``fesrl ... scenario=real`` at these devices."""
        return (
            f"stimulator.port={self.stimulator_path} scenario.sensor.upper_arm_port={self.upper_arm_path} "
            f"scenario.sensor.forearm_port={self.forearm_path} "
            f"scenario.sensor.reference_angle_deg={self.rest_angle_deg:.2f}"
        )

    def _simulate(self) -> None:
        step_s = self.person.step_s
        clock = FixedRateClock(step_s, spin_s=0.0)  # no spinning: the device threads need the GIL
        clock.start()
        index = self.person.channel - 1
        was_active = False
        while not self._closing.is_set():
            output = self.stimulator.output()[index]
            drive = recruitment_drive(output, self.person)
            measurement = self.plant.apply(np.array([drive]), step_s)
            self.pose.angle_deg = float(measurement.values[0])
            with self._lock:
                self._drive = drive
            if output.active != was_active:
                was_active = output.active
                self._event(output, time.monotonic())
            clock.wait()

    def _event(self, output: ChannelOutput, now_s: float) -> None:
        if output.active:
            self.stimulation_on_s, text = now_s, f"stimulation on: {output.current_ma} mA {output.pulse_width_us} us"
        else:
            self.stimulation_off_s, text = now_s, "stimulation off"
        if self.on_event is not None:
            self.on_event(f"{text} (monotonic {now_s:.3f} s, elbow {self.angle_deg:.1f} deg)")

    def close(self) -> None:
        """Stop the simulation and close the three ptys (clients see their ports vanish)."""
        if self._closing.is_set():
            return
        self._closing.set()
        self._thread.join(timeout=1.0)
        for server in (self.stimulator, self.upper_arm, self.forearm):
            server.close()

    def __enter__(self) -> EmulatedPerson:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve(protocol: str, person: PersonConfig, duration_s: float | None = None) -> None:
    """``fesrl emulate``: print the device paths (the stimulator's alone on the first line), run until stopped.

    Stops on SIGINT/SIGTERM (the caller maps SIGTERM to ``SystemExit``) or after ``duration_s`` s.
    """

    def say(line: str) -> None:
        print(line, flush=True)

    with EmulatedPerson(protocol, person, on_event=say) as emulated:
        say(emulated.stimulator_path)
        say(f"imu upper_arm {emulated.upper_arm_path} forearm {emulated.forearm_path}")
        say(f"rest elbow angle {emulated.rest_angle_deg:.2f} deg ({protocol}, person {person})")
        say(f"overrides: {emulated.client_overrides()}")
        deadline = math.inf if duration_s is None else time.monotonic() + duration_s
        try:
            while time.monotonic() < deadline:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
        say("emulator closing")
    sys.stdout.flush()
