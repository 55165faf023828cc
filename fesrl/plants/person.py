"""The simulated person: every physiological setting of a plant in one typed record (the ``person`` config group).

A ``Person`` says how a body answers stimulation: recruitment (threshold, saturation, the fraction of each muscle
surface FES reaches), activation speed, fatigue (model and parameters), and the arm's passive muscle force and
forearm mass. Presets live in ``fesrl/configs/person/<name>.yaml`` (``nominal`` is the calibrated default); the
Hydra runs and ``gymnasium.make(..., person=...)`` read the same files, so there is one source of every value.
How ``nominal`` was calibrated, against which literature targets: ``docs/simulated_person.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import yaml

from fesrl.physiology.fatigue import RienerParams, ThreeCompartmentParams
from fesrl.physiology.recruitment import Recruitment
from fesrl.physiology.strength_duration import StimulusReference
from fesrl.plants.fes_mujoco import PhysiologyConfig
from fesrl.plants.sensing import SensingSettings

FATIGUE_MODEL_NAMES = ("riener", "3cc", "none")
FATIGUE_DRIVES = ("pool", "muscle")
MUSCLE_ROLES = ("elbow_flexors", "elbow_extensors", "knee_extensors", "generic")
"""Muscle groups with their own 3CC-r rates (Xia & Frey-Law 2008; Looft et al. 2018)."""


@dataclass(frozen=True)
class ThreeCompartmentSet:
    """3CC-r rates per muscle group, and one factor on every fatigue and recovery rate.

    Attributes:
        rate_scale: factor on ``F`` and ``R`` of every group (1 = the published rates, fitted to voluntary
            contractions); see ``docs/simulated_person.md`` for the nominal value.
        elbow_flexors, elbow_extensors, knee_extensors, generic: the published rates of each group.
    """

    rate_scale: float
    elbow_flexors: ThreeCompartmentParams
    elbow_extensors: ThreeCompartmentParams
    knee_extensors: ThreeCompartmentParams
    generic: ThreeCompartmentParams

    def __post_init__(self) -> None:
        if not 0.0 < self.rate_scale <= 100.0:
            raise ValueError(f"three_compartment.rate_scale must be in (0, 100], got {self.rate_scale}")

    def for_role(self, role: str) -> ThreeCompartmentParams:
        """The scaled rates of muscle group ``role`` (one of ``MUSCLE_ROLES``)."""
        rates: ThreeCompartmentParams = getattr(self, role)
        return dataclasses.replace(
            rates,
            fatigue_rate=rates.fatigue_rate * self.rate_scale,
            recovery_rate=rates.recovery_rate * self.rate_scale,
        )


@dataclass(frozen=True)
class FatigueSettings:
    """Which fatigue model, what drives it, and both models' parameters.

    Attributes:
        model: ``riener`` (Riener/Veltink fitness), ``3cc`` (3CC-r) or ``none``.
        drive: ``pool``: the recruited pool's activation drives fatigue (the fibres FES recruits are the ones that
            tire); ``muscle``: the whole muscle's activation (``reachable_fraction * A``), several times slower.
        riener: Riener model parameters.
        three_compartment: 3CC-r rates per muscle group.
    """

    model: str
    drive: str
    riener: RienerParams
    three_compartment: ThreeCompartmentSet

    def __post_init__(self) -> None:
        if self.model not in FATIGUE_MODEL_NAMES:
            raise ValueError(f"fatigue.model={self.model!r} is not one of {', '.join(FATIGUE_MODEL_NAMES)}")
        if self.drive not in FATIGUE_DRIVES:
            raise ValueError(f"fatigue.drive={self.drive!r} is not one of {', '.join(FATIGUE_DRIVES)}")


@dataclass(frozen=True)
class LimbSettings:
    """What surface FES reaches in one limb's stimulated muscles.

    Attributes:
        recruitment: recruitment curve of every channel (normalised intensity).
        reachable_fraction: fraction of each stimulated muscle's maximal force that full recruitment reaches.
    """

    recruitment: Recruitment
    reachable_fraction: float

    def __post_init__(self) -> None:
        if not 0.0 < self.reachable_fraction <= 1.0:
            raise ValueError(f"reachable_fraction must be in (0, 1], got {self.reachable_fraction}")


@dataclass(frozen=True)
class ArmSettings(LimbSettings):
    """The arm: recruitment as any limb, plus its passive mechanics.

    Attributes:
        flexor_passive_scale: factor on the passive force of the elbow flexors (biceps group; 1 = myoelbow).
        extensor_passive_scale: factor on the passive force of the elbow extensors (triceps group).
        forearm_mass_kg: forearm-and-hand mass in kg (its inertia scales with it).
    """

    flexor_passive_scale: float = 1.0
    extensor_passive_scale: float = 1.0
    forearm_mass_kg: float = 1.534315

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("flexor_passive_scale", "extensor_passive_scale"):
            if not 0.0 < getattr(self, name) <= 10.0:
                raise ValueError(f"{name} must be in (0, 10], got {getattr(self, name)}")
        if not 0.1 <= self.forearm_mass_kg <= 10.0:
            raise ValueError(f"forearm_mass_kg must be in [0.1, 10] kg, got {self.forearm_mass_kg}")


@dataclass(frozen=True)
class Person:
    """A simulated person (see the module docstring).

    Attributes:
        name: preset name, for logs and reports.
        activation_time_constant_s: ``T_a`` of FES activation dynamics in s.
        fatigue: fatigue model and parameters.
        arm: the arm (vertical and horizontal elbow).
        legs: the legs (cycling).
        sensing: the arm session's sensing and actuation imperfections (IMU noise and drift, a delay, an efficacy
            drift; ``fesrl.plants.sensing``); all zero for the nominal person.
        stimulus: the reference channel the recruitment curves are stated on, and the chronaxie: how a delivered
            pulse (mA, us) becomes an intensity of those curves (``fesrl.physiology.strength_duration``).
    """

    name: str
    activation_time_constant_s: float
    fatigue: FatigueSettings
    arm: ArmSettings
    legs: LimbSettings
    sensing: SensingSettings = field(default_factory=SensingSettings)
    stimulus: StimulusReference = field(default_factory=StimulusReference)

    def __post_init__(self) -> None:
        if not 0.0 < self.activation_time_constant_s <= 5.0:
            raise ValueError(f"activation_time_constant_s must be in (0, 5] s, got {self.activation_time_constant_s}")

    def physiology(
        self, limb: str, muscle_roles: tuple[str, ...], random_initial_fitness: float = 0.6
    ) -> PhysiologyConfig:
        """The plant physiology of ``limb`` (``arm`` or ``legs``) whose stimulated muscles have ``muscle_roles``.

        Args:
            limb: ``arm`` or ``legs``.
            muscle_roles: 3CC-r group of each stimulated muscle, in the plant's order.
            random_initial_fitness: lowest fitness of a random training episode's initial state.
        """
        settings: LimbSettings = getattr(self, limb)
        fatigue = self.fatigue
        return PhysiologyConfig(
            fatigue=None if fatigue.model == "none" else fatigue.model,
            activation_time_constant_s=self.activation_time_constant_s,
            riener=fatigue.riener,
            three_compartment=tuple(fatigue.three_compartment.for_role(role) for role in muscle_roles),
            recruitment=settings.recruitment,
            recruitable_fraction=settings.reachable_fraction,
            random_initial_fitness=random_initial_fitness,
            fatigue_drive=fatigue.drive,
        )


def _build(kind: type, values: Mapping[str, Any], where: str) -> Any:
    """``kind(**values)`` with one-line errors naming ``where`` for unknown or missing keys."""
    if not isinstance(values, Mapping):
        raise ValueError(f"{where} must be a mapping, got {values!r}")
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; expected {', '.join(sorted(names))}")
    numeric = {f.name for f in dataclasses.fields(kind) if f.type in ("float", "int")}
    for name in sorted(numeric & set(values)):
        value = values[name]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{where}.{name}={value!r} must be a finite number")
    try:
        return kind(**values)
    except TypeError as error:
        raise ValueError(f"{where}: {error}") from None
    except ValueError as error:
        text = str(error)
        raise ValueError(text if text.startswith("person") else f"{where}: {text}") from None


def person_from_mapping(values: Mapping[str, Any]) -> Person:
    """A ``Person`` from nested plain values (a preset file or ``cfg.person``); raises ``ValueError``. Values with
    a ``population`` block (``person=population``) are one drawn person: ``person.seed``'s
    (``fesrl.plants.population.draw_person_values``)."""
    if "population" in values or "seed" in values:
        from fesrl.plants.population import draw_person_values

        values = draw_person_values(values, values.get("seed", 0))
    fatigue = dict(values.get("fatigue") or {})
    three = dict(fatigue.get("three_compartment") or {})
    where_3cc = "person.fatigue.three_compartment"
    three_set = _build(
        ThreeCompartmentSet,
        {
            key: value if key == "rate_scale" else _build(ThreeCompartmentParams, value, f"{where_3cc}.{key}")
            for key, value in three.items()
        },
        "person.fatigue.three_compartment",
    )
    fatigue_settings = _build(
        FatigueSettings,
        {
            **fatigue,
            "riener": _build(RienerParams, fatigue.get("riener") or {}, "person.fatigue.riener"),
            "three_compartment": three_set,
        },
        "person.fatigue",
    )

    def limb(name: str, kind: type) -> Any:
        limb_values = dict(values.get(name) or {})
        curve = limb_values.get("recruitment") or {}
        limb_values["recruitment"] = _build(Recruitment, curve, f"person.{name}.recruitment")
        return _build(kind, limb_values, f"person.{name}")

    nested = ("fatigue", "arm", "legs", "sensing", "stimulus")
    rest = {key: value for key, value in values.items() if key not in nested}
    sensing = _build(SensingSettings, values.get("sensing") or {}, "person.sensing")
    stimulus = _build(StimulusReference, values.get("stimulus") or {}, "person.stimulus")
    return _build(
        Person,
        {**rest, "fatigue": fatigue_settings, "arm": limb("arm", ArmSettings), "legs": limb("legs", LimbSettings),
         "sensing": sensing, "stimulus": stimulus},
        "person",
    )  # fmt: skip


def _merged(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``top``'s values over it, nested mappings merged key by key (as Hydra composes a group)."""
    merged = dict(base)
    for key, value in top.items():
        old = merged.get(key)
        merged[key] = _merged(old, value) if isinstance(old, Mapping) and isinstance(value, Mapping) else value
    return merged


def preset_values(name: str) -> dict[str, Any]:
    """The values of the packaged preset ``fesrl/configs/person/<name>.yaml``, its ``defaults`` list (other presets
    it builds on, as Hydra reads it) merged in; raises ``ValueError`` for an unknown name."""
    folder = resources.files("fesrl") / "configs" / "person"
    path = folder / f"{name}.yaml"
    if not path.is_file():
        choices = sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))
        raise ValueError(f"unknown person preset {name!r}; choose one of {', '.join(choices)}")
    own = yaml.safe_load(path.read_text()) or {}
    values: dict[str, Any] = {}
    for entry in own.pop("defaults", []):
        if entry != "_self_":
            values = _merged(values, preset_values(str(entry)))
    return _merged(values, own)


@cache
def person_preset(name: str) -> Person:
    """The packaged preset ``fesrl/configs/person/<name>.yaml`` (``person=population``: its default seed's person);
    raises ``ValueError`` for an unknown name."""
    return person_from_mapping(preset_values(name))


def nominal_person() -> Person:
    """The calibrated default person (``person=nominal``)."""
    return person_preset("nominal")


def resolve_person(person: Person | str | Mapping[str, Any] | None) -> Person:
    """A ``Person`` from a preset name, a mapping of values, a ``Person``, or ``None`` (the nominal person)."""
    if person is None:
        return nominal_person()
    if isinstance(person, Person):
        return person
    if isinstance(person, str):
        return person_preset(person)
    return person_from_mapping(person)
