"""An emulated person behind emulated devices: a RehaStim (ScienceMode 1 or 2) and two BNO055 IMUs on ptys.

The stimulator's output (current, pulse width per channel) drives the simulated vertical arm in real time; the arm's
elbow angle moves the two sensors' orientations, which the BNO055 emulators serve. A client cannot tell it from
hardware at the byte level: ``fesrl train scenario=real`` runs against it unchanged.

The person (``PersonConfig``) is either a preset of the ``person`` group (``person="population", person_seed=K``:
the same person K as ``scenario=real stimulator=sim person=population person.seed=K``, with its sensing
imperfections; ``fesrl.emulator.person``), or, with ``person=None``, the legacy emulated person: the nominal one with
its strength, motor threshold, saturation current and fatigue rate changed, so identification has something to
find. How current becomes recruitment for the legacy person (an assumption, stated so it can be questioned):
recruitment grows linearly with pulse charge ``current * pulse_width`` between the person's threshold and
saturation charges, measured at ``reference_pulse_width_us``; the pulse frequency does not change force (the arm is
stimulated at fused-tetanus rates, 30-50 Hz). A preset person instead gets back the client's normalised intensity
(``fesrl.emulator.person.intensity_from_output``) and applies its own recruitment curve to it.
"""

from __future__ import annotations

import gc
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from fesrl.emulator.imu import ArmPose, Bno055Emulator
from fesrl.emulator.imu_server import PtyBno055Server
from fesrl.emulator.person import ServedImperfections, check_person_seed, intensity_from_output, served_person
from fesrl.emulator.stimulator import ChannelOutput, PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.physiology.recruitment import Recruitment
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import Person, nominal_person
from fesrl.plants.realtime import FixedRateClock
from fesrl.sensors.elbow_angle import quat_from_axis_angle
from fesrl.stim.current import CurrentRange

PROTOCOLS = ("rehastim1", "rehastim2")
ARM_TIMESTEP_S = 0.002
"""MuJoCo timestep of ``myoelbow_1dof6muscles`` as shipped, in s."""
LEGACY_FIELDS = ("strength", "threshold_ma", "saturation_ma", "fatigue_rate")
"""The legacy emulated person's numbers: left at their defaults when a preset ``person`` is served."""
DEFAULT_CURRENT_RANGE = CurrentRange(10.0, 40.0, 300)
"""``_rehastim_base.yaml``'s ``current_min_ma``, ``current_max_ma`` (mA) and ``pulse_width_us`` (us)."""


@dataclass(frozen=True)
class PersonConfig:
    """The emulated volunteer.

    Attributes:
        person: a ``person`` preset to serve (``nominal``, ``population``), or ``None`` for the legacy person below.
        person_seed: which person of a population preset (``person.seed``), also the seed of its angle noise.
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

    person: str | None = None
    person_seed: int = 1000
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
        check_person_seed(self.person_seed)
        if self.person is not None:
            defaults = {f.name: f.default for f in fields(PersonConfig)}
            changed = [name for name in LEGACY_FIELDS if getattr(self, name) != defaults[name]]
            if changed:
                raise ValueError(f"person={self.person} conflicts with {', '.join(changed)} (the legacy person's "
                                 "numbers): leave them at their defaults, or set person=null")  # fmt: skip
            self.served()  # an unknown preset is refused here

    def served(self) -> Person | None:
        """The preset ``Person`` served (``None``: the legacy person); raises ``ValueError``."""
        return None if self.person is None else served_person(self.person, self.person_seed)

    def describe(self) -> str:
        """Which person this is, in one line (``population-1003``, or the legacy person's numbers)."""
        if self.person is not None:
            return served_person(self.person, self.person_seed).name
        numbers = " ".join(f"{name}={getattr(self, name)}" for name in LEGACY_FIELDS)
        return f"emulated ({numbers} at {self.reference_pulse_width_us:g} us)"


STALL_REPORT_S = 0.03
"""The emulated person's simulation step waking this late (s) is said on stdout: its devices answered late too, so
a client's stale angle can be traced to the emulator (``docs/realtime.md``)."""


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


class EmulatedArm:
    """The person's arm stepped by one channel's output: what the emulator's simulation thread runs, in process
    (no threads, no ptys), on a simulation clock of ``config.step_s`` per ``step``.

    A preset person is ``ArmPlant("vertical", person)`` (as the simulated session's ``SimulatedPerson``) fed the
    client's intensity (``intensity_from_output``) through the person's delay and efficacy drift; the angle served
    carries its IMU noise and bias (``fesrl.emulator.person``). The legacy person: ``person_plant`` fed
    ``recruitment_drive``, the angle served as it is.

    Args:
        config: the person.
        current_range: the client's current range of ``config.channel`` (mA, mA, us), inverted for a preset person.
    """

    def __init__(self, config: PersonConfig, current_range: CurrentRange = DEFAULT_CURRENT_RANGE) -> None:
        if not current_range.pulse_width_us > 0:
            raise ValueError(f"pulse_width_us must be > 0, got {current_range.pulse_width_us}")
        self.config, self.current_range = config, current_range
        self.person = config.served()
        if self.person is None:
            self.plant, self.imperfections = person_plant(config), None
        else:
            self.plant = ArmPlant("vertical", self.person, random_initial_fitness=1.0)
            self.imperfections = ServedImperfections(self.person.sensing, config.step_s, config.person_seed)
        self.rest_angle_deg = float(self.plant.reset(np.random.default_rng(0), randomize=False).values[0])
        self.true_angle_deg = self.rest_angle_deg
        self.drive = 0.0
        """What the plant was last fed: recruitment drive (legacy) or normalised intensity (preset), in [0, 1]."""
        self.time_s = 0.0
        self.first_on_s: float | None = None

    def step(self, output: ChannelOutput) -> float:
        """Advance ``config.step_s`` s under ``output``; the elbow angle the IMUs serve now, in deg."""
        if output.active and self.first_on_s is None:
            self.first_on_s = self.time_s
        if self.imperfections is None:
            self.drive = recruitment_drive(output, self.config)
        else:
            since_s = None if self.first_on_s is None else self.time_s - self.first_on_s
            self.drive = self.imperfections.deliver(intensity_from_output(output, self.current_range), since_s)
        self.true_angle_deg = float(self.plant.apply(np.array([self.drive]), self.config.step_s).values[0])
        self.time_s += self.config.step_s
        if self.imperfections is None:
            return self.true_angle_deg
        return self.imperfections.sense(self.true_angle_deg)


class EmulatedPerson:
    """The person, the stimulator and the IMUs, all running in background threads until ``close()``.

    Args:
        protocol: ``rehastim1`` (ScienceMode 1) or ``rehastim2`` (ScienceMode 2, with its 1200 ms watchdog).
        person: the volunteer.
        on_event: called with one line of text for every stimulation on/off change (from the simulation thread).
        current_range: the client's current range of ``person.channel`` (``stimulator.current_min_ma``,
            ``current_max_ma``, ``pulse_width_us``), which a preset person's emulator inverts.

    Attributes:
        stimulator_path, upper_arm_path, forearm_path: the three pty paths for the clients.
        rest_angle_deg: the unstimulated elbow angle, what a goniometer would read before the session.
    """

    def __init__(
        self,
        protocol: str,
        person: PersonConfig | None = None,
        on_event: Callable[[str], None] | None = None,
        current_range: CurrentRange = DEFAULT_CURRENT_RANGE,
    ) -> None:
        if protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
        self.person = person or PersonConfig()
        self.on_event = on_event
        self.arm = EmulatedArm(self.person, current_range)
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


def serve(
    protocol: str,
    person: PersonConfig,
    duration_s: float | None = None,
    current_range: CurrentRange = DEFAULT_CURRENT_RANGE,
) -> None:
    """``fesrl emulate``: print the device paths (the stimulator's alone on the first line), run until stopped.

    Stops on SIGINT/SIGTERM (the caller maps SIGTERM to ``SystemExit``) or after ``duration_s`` s. SIGUSR1 makes the
    stimulator ``silent`` from then on (it still executes commands, its replies are lost: an unconfirmed stop).
    """

    def say(line: str) -> None:
        print(line, flush=True)

    with EmulatedPerson(protocol, person, on_event=say, current_range=current_range) as emulated:
        c = current_range
        say(emulated.stimulator_path)
        say(f"imu upper_arm {emulated.upper_arm_path} forearm {emulated.forearm_path}")
        mapping = "" if person.person is None else (
            f": intensity 0-1 is {c.current_min_ma:g}-{c.current_max_ma:g} mA at {c.pulse_width_us} us")  # fmt: skip
        say(f"person {person.describe()} on channel {person.channel}{mapping}")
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
