"""An emulated person behind emulated devices: a RehaStim (ScienceMode 1 or 2) and two BNO055 IMUs on ptys.

The stimulator's output (current, pulse width per channel) drives the simulated vertical arm in real time; the arm's
elbow angle moves the two sensors' orientations, which the BNO055 emulators serve. A client cannot tell it from
hardware at the byte level: ``fesrl train scenario=real`` runs against it unchanged.

One person, one physics: the person (``PersonConfig``) is a preset of the ``person`` group (``person="nominal"``,
or ``person="population", person_seed=K``: the same person K as ``scenario=real stimulator=sim person=population
person.seed=K``, with its sensing imperfections; ``fesrl.emulator.person``), and its arm is the same
``ArmPlant("vertical", person)`` the simulated session steps. The pulses the emulated device delivers (mA, us)
become the intensity of the person's recruitment curves by the same strength-duration mapping as the simulation's
device path (``fesrl.physiology.strength_duration.equivalent_intensity`` on the person's reference channel,
``person.stimulus``), so recruitment depends on what the person receives, not on the client's configured current
range. The arm is stepped every ``step_s`` (4 ms), within one of the plant's 20 ms activation spans
(``fesrl.plants.fes_mujoco.ACTIVATION_STEP_S``), so it moves as the simulation's arm stepped per control period.
The pulse frequency does not change force (the arm is stimulated at fused-tetanus rates, 30-50 Hz).
"""

from __future__ import annotations

import gc
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fesrl.emulator.imu import ArmPose, Bno055Emulator
from fesrl.emulator.imu_server import PtyBno055Server
from fesrl.emulator.person import ServedImperfections, check_person_seed, pulse_intensity, served_person
from fesrl.emulator.stimulator import ChannelOutput, PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import Person
from fesrl.plants.realtime import FixedRateClock
from fesrl.sensors.elbow_angle import quat_from_axis_angle

PROTOCOLS = ("rehastim1", "rehastim2")
ARM_TIMESTEP_S = 0.002
"""MuJoCo timestep of ``myoelbow_1dof6muscles`` as shipped, in s."""


@dataclass(frozen=True)
class PersonConfig:
    """The emulated volunteer.

    Attributes:
        person: the ``person`` preset served (``nominal``, ``population``).
        person_seed: which person of a population preset (``person.seed``), also the seed of its angle noise.
        channel: the stimulator channel (1-8) whose electrodes sit on the biceps.
        step_s: real-time simulation step, in s: a multiple of the arm model's 2 ms timestep, up to 20 ms.
        upper_arm_tilt_deg: the upper-arm sensor's mounting, a rotation about its x axis, in deg.
        forearm_misalignment_deg: the forearm sensor's mounting error, a rotation about its x axis, in deg.
    """

    person: str = "nominal"
    person_seed: int = 1000
    channel: int = 1
    step_s: float = 0.004
    upper_arm_tilt_deg: float = 12.0
    forearm_misalignment_deg: float = 3.0

    def __post_init__(self) -> None:
        steps = self.step_s / ARM_TIMESTEP_S
        if not (0 < self.step_s <= 0.02 and abs(steps - round(steps)) < 1e-9):
            raise ValueError(f"step_s must be a multiple of {ARM_TIMESTEP_S} s up to 0.02 s, got {self.step_s}")
        if not 1 <= self.channel <= 8:
            raise ValueError(f"channel must be 1-8, got {self.channel}")
        check_person_seed(self.person_seed)
        self.served()  # an unknown preset is refused here

    def served(self) -> Person:
        """The ``Person`` served; raises ``ValueError``."""
        return served_person(self.person, self.person_seed)

    def describe(self) -> str:
        """Which person this is, in one line (``nominal``, ``population-1003``)."""
        return self.served().name


STALL_REPORT_S = 0.03
"""The emulated person's simulation step waking this late (s) is said on stdout: its devices answered late too, so
a client's stale angle can be traced to the emulator (``docs/realtime.md``)."""


class EmulatedArm:
    """The person's arm stepped by one channel's output: what the emulator's simulation thread runs, in process
    (no threads, no ptys), on a simulation clock of ``config.step_s`` per ``step``.

    ``ArmPlant("vertical", person)`` (as the simulated session's ``SimulatedPerson``) fed the intensity of the
    person's curves that the delivered pulse stands for (``fesrl.emulator.person.pulse_intensity``) through the
    person's delay and efficacy drift; the angle served carries its IMU noise and bias (``fesrl.emulator.person``).

    Args:
        config: the person.
    """

    def __init__(self, config: PersonConfig) -> None:
        self.config = config
        self.person = config.served()
        self.plant = ArmPlant("vertical", self.person, random_initial_fitness=1.0)
        self.imperfections = ServedImperfections(self.person.sensing, config.step_s, config.person_seed)
        self.rest_angle_deg = float(self.plant.reset(np.random.default_rng(0), randomize=False).values[0])
        self.true_angle_deg = self.rest_angle_deg
        self.drive = 0.0
        """What the plant was last fed: the intensity of the person's curves, delayed and drifted, in [0, 1]."""
        self.time_s = 0.0
        self.stimulated_s = 0.0
        """Seconds with the channel on so far: the efficacy drift's clock, as a simulated session's person counts
        it (``fesrl.plants.sensing.DriftClock``), so rests and the host's computing time do not drift the person."""

    def step(self, output: ChannelOutput) -> float:
        """Advance ``config.step_s`` s under ``output``; the elbow angle the IMUs serve now, in deg."""
        self.drive = self.imperfections.deliver(pulse_intensity(output, self.person.stimulus), self.stimulated_s)
        if output.active:
            self.stimulated_s += self.config.step_s
        self.true_angle_deg = float(self.plant.apply(np.array([self.drive]), self.config.step_s).values[0])
        self.time_s += self.config.step_s
        return self.imperfections.sense(self.true_angle_deg)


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
        self,
        protocol: str,
        person: PersonConfig | None = None,
        on_event: Callable[[str], None] | None = None,
    ) -> None:
        if protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
        self.person = person or PersonConfig()
        self.on_event = on_event
        self.arm = EmulatedArm(self.person)
        self.plant = self.arm.plant
        self.rest_angle_deg = self.arm.rest_angle_deg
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
        """What the arm is fed now, in [0, 1] (``EmulatedArm.drive``)."""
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
            self.pose.angle_deg = self.arm.step(output)
            with self._lock:
                self._drive = self.arm.drive
            if output.active != was_active:
                was_active = output.active
                self._event(output, time.monotonic())
            late_s = clock.wait()
            if late_s >= STALL_REPORT_S and self.on_event is not None:  # the emulator's process was held up
                self.on_event(f"emulator held up: the simulation woke {1e3 * late_s:.0f} ms late "
                              f"(monotonic {time.monotonic():.3f} s)")  # fmt: skip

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

    Stops on SIGINT/SIGTERM (the caller maps SIGTERM to ``SystemExit``) or after ``duration_s`` s. SIGUSR1 makes the
    stimulator ``silent`` from then on (it still executes commands, its replies are lost: an unconfirmed stop).
    """

    def say(line: str) -> None:
        print(line, flush=True)

    with EmulatedPerson(protocol, person, on_event=say) as emulated:
        ref = emulated.arm.person.stimulus
        say(emulated.stimulator_path)
        say(f"imu upper_arm {emulated.upper_arm_path} forearm {emulated.forearm_path}")
        say(f"person {emulated.arm.person.name} on channel {person.channel}: intensity 0-1 of its curves is "
            f"{ref.current_min_ma:g}-{ref.current_max_ma:g} mA at {ref.pulse_width_us:g} us, "
            f"chronaxie {ref.chronaxie_us:.0f} us")  # fmt: skip
        say(f"rest elbow angle {emulated.rest_angle_deg:.2f} deg ({protocol})")
        say(f"overrides: {emulated.client_overrides()}")
        # Everything set up so far lives as long as the emulator: no later collection needs to scan it, so the
        # collector's pauses stay short and the emulated devices answer on time (fesrl.plants.collector).
        gc.collect()
        gc.freeze()
        deadline = math.inf if duration_s is None else time.monotonic() + duration_s
        signal.signal(signal.SIGUSR1, lambda *_: setattr(emulated.stimulator, "silent", True))  # a broken TX line
        try:
            while time.monotonic() < deadline:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
        say("emulator closing")
    sys.stdout.flush()
