"""Generate ``fesrl/plants/assets/cycling_legs.xml``: a planar 18-muscle lower-limb model on an FES-cycling crank.

Sources (the figures below are copied from them; nothing is read at run time):

- OpenSim ``gait10dof18musc`` (opensim-org/opensim-models, Models/Gait10dof18musc; Ajay Seth et al., OpenSim /
  Stanford NMBL, after Delp et al. 1990, Yamaguchi & Zajac 1989, Anderson & Pandy 1999/2001; CC BY 3.0): bodies,
  joints, muscle path points, optimal fibre and tendon slack lengths.
- de Sousa et al. FES-cycling model (anacsousa1/opensim-fes-cycling-control, Model/FESCyclingModel.osim; de Sousa,
  Ramos, Narvaez Dorado, da Fonseca & Bo 2016, IFAC-PapersOnLine 49(32):204-209): rig geometry, the muscle
  parameters it changed (max isometric forces, glut_max path and lengths, vasti and gastroc lengths).

Two passes: (1) compile a copy with free ankles and no pedal constraints so that MuJoCo's compiler computes every
muscle's lengthrange over the whole joint ranges (``<compiler><lengthrange>``); (2) write the final model, ankles
locked by leaving the ankle joint out, with those lengthranges written into each muscle (so locking keeps them).

Usage: ``python scripts/build_cycling_mjcf.py [--out PATH] [--report]``.
"""

from __future__ import annotations

import argparse
import math
import textwrap
from pathlib import Path

import mujoco
import numpy as np

OUT_PATH = Path(__file__).resolve().parents[1] / "fesrl" / "plants" / "assets" / "cycling_legs.xml"

# --- Rig (de Sousa's FESCyclingModel.osim, cycling.md). OpenSim frame: x forward, y up, z right; origin = axle. ---
PELVIS_POS_M = (-0.7, 0.05, 0.0)  # pelvis origin relative to the crank axle (pelvis_tx, pelvis_ty locked)
PELVIS_TILT_DEG = 45.0  # pelvis_tilt locked at 0.785398 rad (reclined)
CRANK_RADIUS_M = 0.153
PEDAL_LATERAL_M = 0.106  # +right / -left
CRANK_MASS_KG = 2.0
CRANK_INERTIA_KG_M2 = 1.0  # as in the .osim file (about every axis)
PEDAL_POINT_IN_CALCN_M = (0.10044, -0.031423)  # pedal axle under the midfoot, from de Sousa's start poses

# --- Skeleton (gait10dof18musc; right side, left = z mirrored). ---
HIP_IN_PELVIS_M = (-0.0707, -0.0661, 0.0835)
# Knee: the moving knee centre (SimmSpline tibia origin) is replaced by a pin at its mean position over 40-115 deg
# flexion ("cycling_pin" in the reference data; at most 11.6 mm off the spline path in that range).
KNEE_PIN_IN_FEMUR_M = (0.002882, -0.410564, 0.0)
ANKLE_IN_TIBIA_M = (0.0, -0.43, 0.0)
CALCN_IN_TALUS_M = (-0.04877, -0.04195, 0.00792)  # subtalar weld
TOES_IN_CALCN_M = (0.1788, -0.002, 0.00108)  # mtp weld
HIP_RANGE_DEG = (-120.0, 120.0)
KNEE_RANGE_DEG = (-120.0, 10.0)  # negative = flexion
ANKLE_RANGE_DEG = (-90.0, 90.0)  # used only in pass 1 (lengthranges); the final model has no ankle joint

# (mass kg, mass centre m, [Ixx, Iyy, Izz] kg m^2 about the mass centre)
FEMUR_INERTIAL = (9.3014, (0.0, -0.17, 0.0), (0.1339, 0.0351, 0.1412))
TIBIA_INERTIAL = (3.7075, (0.0, -0.1867, 0.0), (0.0504, 0.0051, 0.0511))
TALUS_INERTIAL = (0.1, (0.0, 0.0, 0.0), (0.001, 0.001, 0.001))
CALCN_INERTIAL = (1.25, (0.1, 0.03, 0.0), (0.0014, 0.0039, 0.0041))
TOES_INERTIAL = (0.2166, (0.0346, 0.006, -0.0175), (0.0001, 0.0002, 0.0001))

# --- Muscles: (name, max isometric force N, optimal fibre length m, tendon slack length m, pennation rad, path). ---
# Max isometric forces: de Sousa's set (cycling.md, FESCyclingModel.osim), not the current gait10dof18musc one,
# because the stimulation windows and PID gains we reuse were tuned on de Sousa's model. The other parameters that
# de Sousa changed (glut_max path and lengths, vasti and gastroc lengths) are taken from that file too.
# Path: (body, point) with body in {pelvis, femur, tibia, calcn}; right-side coordinates.
# Simplified: rect_fem P3 / vasti P4 (MovingPathPoints, patella) are fixed at their spline values at 80 deg knee
# flexion (the mid-cycling knee angle; the values de Sousa's file caches). The ConditionalPathPoints are left out:
# rect_fem P2 and vasti P3 (on beyond 84 / 81 deg flexion; without them the knee-extensor moment arms stay positive,
# 9-40 mm, over the whole knee range), gastroc P2 (on below 45 deg flexion, outside the cycling range) and psoas P3
# (off beyond 45 deg hip flexion, i.e. through most of the cycle). Psoas P2 becomes a wrap cylinder (WRAPS), so
# site names are renumbered: iliopsoas p1 = psoas P1, p2 = P4, p3 = P5; rect_fem p2 = P3; vasti p3 = P4.
MUSCLES = (
    (
        "hamstrings",
        1500.0,
        0.109,
        0.326,
        0.0,
        (
            ("pelvis", (-0.12596, -0.10257, 0.06944)),
            ("tibia", (-0.0301, -0.036, 0.02943)),
            ("tibia", (-0.0234, -0.0563, 0.0343)),
        ),
    ),
    (
        "bifemsh",
        804.0,
        0.173,
        0.089,
        0.40142573,
        (
            ("femur", (0.005, -0.2111, 0.0234)),
            ("tibia", (-0.0301, -0.036, 0.02943)),
            ("tibia", (-0.0234, -0.0563, 0.0343)),
        ),
    ),
    (
        "glut_max",
        1000.0,
        0.1569,
        0.0733,
        0.0,
        (
            ("pelvis", (-0.1317, 0.0087, 0.0462)),
            ("pelvis", (-0.1344, -0.0609, 0.0813)),
            ("femur", (-0.045, -0.0584, 0.0252)),
            ("femur", (-0.0156, -0.1016, 0.0419)),
        ),
    ),
    (
        "iliopsoas",
        2342.0,
        0.1,
        0.16,
        0.13962634,
        (
            ("pelvis", (-0.0647, 0.0887, 0.0289)),
            ("femur", (0.0016, -0.0507, 0.0038)),
            ("femur", (-0.0188, -0.0597, 0.0104)),
        ),
    ),
    (
        "rect_fem",
        2000.0,
        0.114,
        0.31,
        0.08726646,
        (
            ("pelvis", (-0.0295, -0.0311, 0.0968)),
            ("tibia", (0.0307615, 0.0253146, 0.0014)),
        ),
    ),
    (
        "vasti",
        1000.0,
        0.107,
        0.116,
        0.05235988,
        (
            ("femur", (0.029, -0.1924, 0.031)),
            ("femur", (0.0335, -0.2084, 0.0285)),
            ("tibia", (0.0234583, 0.0275151, 0.0018)),
        ),
    ),
    (
        "gastroc",
        2500.0,
        0.09,
        0.36,
        0.29670597,
        (
            ("femur", (-0.019, -0.3929, -0.0235)),
            ("calcn", (0.0, 0.031, -0.0053)),
        ),
    ),
    (
        "soleus",
        5137.0,
        0.05,
        0.25,
        0.43633231,
        (
            ("tibia", (-0.0024, -0.1533, 0.0071)),
            ("calcn", (0.0, 0.031, -0.0053)),
        ),
    ),
    (
        "tib_ant",
        3000.0,
        0.098,
        0.223,
        0.08726646,
        (
            ("tibia", (0.0179, -0.1624, 0.0115)),
            ("tibia", (0.0329, -0.3951, -0.0177)),
            ("calcn", (0.1166, 0.0178, -0.0305)),
        ),
    ),
)

# Wrap cylinders (axis = z, the joint axis): (name, body, centre m, radius m, side-site offset from the centre m,
# muscle wrapped, index in the path where the wrap goes). The side site picks the side the path passes.
# iliopsoas: with psoas P3 off (as in OpenSim beyond 45 deg hip flexion) the via point P2 on the pelvic brim would
# drag the path below the hip at deep flexion and flip iliopsoas into a hip extensor (about 100 deg flexion on).
# A cylinder whose front touches P2 replaces that via point: it holds the path in front of the hip when the hip is
# extended and lets go at deep flexion, so the moment arm stays a flexor's across the hip range.
BRIM_RADIUS_M = 0.03
WRAPS = (
    (
        "pelvic_brim",
        "pelvis",
        (-0.0238 - BRIM_RADIUS_M, -0.057, 0.0759),
        BRIM_RADIUS_M,
        (BRIM_RADIUS_M + 0.02, 0.0, 0.0),
        "iliopsoas",
        1,
    ),
)

# MuJoCo muscle curve parameters chosen to follow OpenSim's Millard2012 curves (gait10dof18musc settings).
MAX_CONTRACTION_VELOCITY = 10.0  # optimal fibre lengths per s (OpenSim max_contraction_velocity)
ECCENTRIC_FORCE_MAX = 1.4  # max_eccentric_velocity_force_multiplier
ACTIVE_LENGTH_MIN, ACTIVE_LENGTH_MAX = 0.5, 1.8  # MuJoCo lmin, lmax; Millard's active curve spans 0.47 to 1.8
# MuJoCo's passive curve is quadratic from 1 to (1 + lmax) / 2 = 1.4 (reaching fpmax / 2), then linear; fpmax = 0.8
# puts 1.0 F0 at 1.7 optimal lengths, as Millard's default fibre force-length curve (strain 0.7 at 1 F0).
PASSIVE_FORCE_FPMAX = 0.8
ACTIVATION_TIMECONST_S = (0.01, 0.04)  # OpenSim activation / deactivation time constants

# Simulation.
TIMESTEP_S = 0.002
PEDAL_SOLREF = (0.004, 1.0)  # time constant 2 timesteps at 2 ms: stiff enough to keep drift well under 2 mm
PEDAL_SOLIMP = (0.95, 0.99, 0.001)

LEG_CAPSULE_RADIUS_M = 0.04
RGBA = {"bone": "0.9 0.87 0.8 1", "crank": "0.3 0.3 0.35 1", "wrap": "0.5 0.5 0.9 0.3"}


def _fmt(values: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _mirror(point: tuple[float, ...], side: str) -> tuple[float, ...]:
    """Right-side OpenSim point -> ``side`` (left = z mirrored)."""
    return point if side == "r" else (point[0], point[1], -point[2])


def _foot_inertial() -> tuple[float, np.ndarray, np.ndarray]:
    """Talus + calcn + toes lumped into one rigid foot (ankle locked), in the calcn frame.

    Returns:
        mass (kg), mass centre (3,) m, full inertia [xx, yy, zz, xy, xz, yz] kg m^2 about the mass centre.
    """
    parts = (
        (TALUS_INERTIAL, -np.asarray(CALCN_IN_TALUS_M)),
        (CALCN_INERTIAL, np.zeros(3)),
        (TOES_INERTIAL, np.asarray(TOES_IN_CALCN_M)),
    )
    mass = sum(p[0][0] for p in parts)
    com = sum(m * (offset + np.asarray(c)) for (m, c, _), offset in parts) / mass
    inertia = np.zeros((3, 3))
    for (m, c, diag), offset in parts:
        r = offset + np.asarray(c) - com
        inertia += np.diag(diag) + m * (r @ r * np.eye(3) - np.outer(r, r))
    full = np.array([inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]])
    return mass, com, full


def _sites(body: str, side: str, indent: str) -> str:
    """Path-point sites of every muscle attached to ``body`` (and wrap side sites)."""
    lines = []
    for name, *_, path in MUSCLES:
        for i, (b, point) in enumerate(path):
            if b == body:
                lines.append(f'{indent}<site name="{name}_{side}_p{i + 1}" pos="{_fmt(_mirror(point, side))}"/>')
    for wrap, b, centre, radius, side_offset, *_ in WRAPS:
        if b == body:
            c, s = np.asarray(_mirror(centre, side)), np.asarray(side_offset)
            lines.append(
                f'{indent}<geom name="{wrap}_{side}" class="wrap" type="cylinder" pos="{_fmt(c)}" '
                f'size="{radius:g} 0.02"/>'
            )
            lines.append(f'{indent}<site name="{wrap}_{side}_side" pos="{_fmt(c + s)}"/>')
    return "\n".join(lines)


def _leg(side: str, free_ankle: bool) -> str:
    """Femur, tibia and foot bodies of one leg (OpenSim frame, inside the pelvis body)."""
    fm, fc, fi = FEMUR_INERTIAL
    tm, tc, ti = TIBIA_INERTIAL
    pm, pc, pi = _foot_inertial()
    pc, pi = _mirror(tuple(pc), side), pi * (np.array([1, 1, 1, 1, -1, -1]) if side == "l" else 1)
    attach = (*PEDAL_POINT_IN_CALCN_M, PEDAL_LATERAL_M - HIP_IN_PELVIS_M[2] - CALCN_IN_TALUS_M[2])
    ankle = np.asarray(ANKLE_IN_TIBIA_M)
    if free_ankle:
        foot_open = (
            f'        <body name="talus_{side}" pos="{_fmt(ankle)}">\n'
            f'          <joint name="ankle_angle_{side}" range="{_fmt(ANKLE_RANGE_DEG)}"/>\n'
            f'          <body name="calcn_{side}" pos="{_fmt(_mirror(CALCN_IN_TALUS_M, side))}">\n'
        )
        foot_close = "          </body>\n        </body>"
    else:
        calcn_pos = ankle + np.asarray(_mirror(CALCN_IN_TALUS_M, side))
        foot_open = f'        <body name="calcn_{side}" pos="{_fmt(calcn_pos)}">\n'
        foot_close = "        </body>"
    toe = _mirror(TOES_IN_CALCN_M, side)
    return f"""    <body name="femur_{side}" pos="{_fmt(_mirror(HIP_IN_PELVIS_M, side))}">
      <inertial pos="{_fmt(_mirror(fc, side))}" mass="{fm}" diaginertia="{_fmt(fi)}"/>
      <joint name="hip_flexion_{side}" range="{_fmt(HIP_RANGE_DEG)}"/>
      <geom class="bone" fromto="0 0 0 {_fmt(_mirror(KNEE_PIN_IN_FEMUR_M, side))}"/>
{_sites("femur", side, "      ")}
      <body name="tibia_{side}" pos="{_fmt(_mirror(KNEE_PIN_IN_FEMUR_M, side))}">
        <inertial pos="{_fmt(_mirror(tc, side))}" mass="{tm}" diaginertia="{_fmt(ti)}"/>
        <joint name="knee_angle_{side}" range="{_fmt(KNEE_RANGE_DEG)}"/>
        <geom class="bone" fromto="0 0 0 {_fmt(ankle)}" size="0.035"/>
{_sites("tibia", side, "        ")}
{foot_open}          <inertial pos="{_fmt(pc)}" mass="{pm:.6g}" fullinertia="{_fmt(pi)}"/>
          <geom class="bone" fromto="0 0 0 {_fmt(toe)}" size="0.03"/>
          <site name="foot_attach_{side}" pos="{_fmt(_mirror(attach, side))}" size="0.01"/>
{_sites("calcn", side, "          ")}
{foot_close}
      </body>
    </body>"""


def _tendons() -> str:
    lines = []
    for side in ("r", "l"):
        for name, *_, path in MUSCLES:
            lines.append(f'    <spatial name="{name}_{side}">')
            points = [f'      <site site="{name}_{side}_p{i + 1}"/>' for i in range(len(path))]
            for wrap, *_, muscle, index in WRAPS:
                if muscle == name:
                    points.insert(index, f'      <geom geom="{wrap}_{side}" sidesite="{wrap}_{side}_side"/>')
            lines += [*points, "    </spatial>"]
    return "\n".join(lines)


def _actuators(lengthranges: dict[str, tuple[float, float]] | None) -> str:
    lines = []
    for side in ("r", "l"):
        for name, force, lopt, tsl, pennation, _ in MUSCLES:
            attrs = f'name="{name}_{side}" tendon="{name}_{side}" force="{force:g}"'
            if lengthranges is not None:
                lo, hi = lengthranges[f"{name}_{side}"]
                # MuJoCo reads a negative range as unset; where the geometric minimum is shorter than the tendon
                # slack (fibre length <= 0, only at extreme poses) the lower end moves to the slack length.
                # MuJoCo's length map is linear beyond the range ends, so the map itself is unchanged.
                lo = max(lo, tsl)
                along = lopt * math.cos(pennation)  # rigid tendon, constant pennation
                attrs += f' lengthrange="{lo:.6f} {hi:.6f}" range="{(lo - tsl) / along:.4f} {(hi - tsl) / along:.4f}"'
            lines.append(f"    <muscle {attrs}/>")
    return "\n".join(lines)


def _equalities() -> str:
    solref, solimp = _fmt(PEDAL_SOLREF), _fmt(PEDAL_SOLIMP)
    return "\n".join(
        f'    <connect name="foot_pedal_{s}" site1="foot_attach_{s}" site2="pedal_{s}" solref="{solref}" '
        f'solimp="{solimp}"/>'
        for s in ("r", "l")
    )


HEADER = """<!--
  fesrl cycling_legs: planar (sagittal) 18-muscle lower-limb model on a frictionless FES-cycling crank.
  GENERATED by scripts/build_cycling_mjcf.py; edit that script, not this file.

  Credits:
  - Skeleton and muscles: OpenSim gait10dof18musc, Ajay Seth et al., OpenSim / Stanford NMBL (Delp et al. 1990;
    Yamaguchi & Zajac 1989; Anderson & Pandy 1999, 2001). Licensed CC BY 3.0
    (http://creativecommons.org/licenses/by/3.0/). Changed here: converted to MuJoCo, planar knee pin, fixed
    patellar points, wrap cylinders instead of conditional path points, talus/calcn/toes lumped, ankles locked.
  - FES-cycling rig and muscle forces: de Sousa, Ramos, Narvaez Dorado, da Fonseca & Bo (2016), "A Comparative Study
    on Control Strategies for FES Cycling Using a Detailed Musculoskeletal Model", IFAC-PapersOnLine 49(32):204-209
    (anacsousa1/opensim-fes-cycling-control, Model/FESCyclingModel.osim). Max isometric forces are de Sousa's set
    (not the current gait10dof18musc one), with de Sousa's glut_max path and lengths and vasti/gastroc lengths,
    because the stimulation windows and PID gains we reuse were tuned on de Sousa's model.

  Frames: the "rig" frame is OpenSim's (x forward, y up, z right), origin at the crank axle, turned +90 deg about
  world x so that world z is up. Every hinge turns about rig z; crank qpos > 0 = forward pedalling, 0 = right pedal
  at the top. Feet are pinned to the pedal axles by connect equalities (the OpenSim model used contact).
  Muscle lengthranges were computed by MuJoCo's compiler on a copy with free ankles and no pedal constraints (lower
  ends below the tendon slack length raised to it); each muscle's range maps them to the normalised fibre length
  (l - tendon_slack) / (optimal_fibre * cos(pennation)) of a rigid-tendon OpenSim muscle. vmax 10, fvmax 1.4,
  lmax 1.8 and fpmax 0.8 follow OpenSim's Millard2012 curves. Simplified: knee pin at the mean moving-knee centre
  (<= 11.6 mm off over 40-115 deg flexion); patellar moving points fixed at 80 deg flexion; conditional points left
  out; a pelvic-brim wrap cylinder keeps iliopsoas a hip flexor; pedals and foot supports massless.
-->
"""


def _rig(final: bool) -> str:
    """Pelvis with both legs, and the crank, in the OpenSim-axes rig frame."""
    pedal_r = (0.0, CRANK_RADIUS_M, PEDAL_LATERAL_M)
    pedal_l = (0.0, -CRANK_RADIUS_M, -PEDAL_LATERAL_M)
    legs = textwrap.indent(textwrap.dedent(_leg("r", not final) + "\n" + _leg("l", not final)), "  ")
    return f"""<body name="pelvis" pos="{_fmt(PELVIS_POS_M)}" euler="0 0 {PELVIS_TILT_DEG:g}">
  <geom class="bone" fromto="-0.07 -0.066 -0.09 -0.07 -0.066 0.09" size="0.05"/>
{_sites("pelvis", "r", "  ")}
{_sites("pelvis", "l", "  ")}
{legs}
</body>
<body name="crank_body">
  <inertial pos="0 0 0" mass="{CRANK_MASS_KG:g}" diaginertia="{_fmt((CRANK_INERTIA_KG_M2,) * 3)}"/>
  <joint name="crank" axis="0 0 -1"/>
  <geom type="capsule" fromto="{_fmt(pedal_r)} {_fmt(pedal_l)}" size="0.015" rgba="{RGBA["crank"]}"/>
  <site name="pedal_r" pos="{_fmt(pedal_r)}" size="0.012"/>
  <site name="pedal_l" pos="{_fmt(pedal_l)}" size="0.012"/>
</body>"""


def build_xml(final: bool, lengthranges: dict[str, tuple[float, float]] | None = None) -> str:
    """MJCF text. ``final=False``: free ankles, no pedal constraints (for the compiler's lengthranges)."""
    return f"""{HEADER if final else ""}<mujoco model="fesrl_cycling_legs">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true">
    <lengthrange mode="muscle" useexisting="true"/>
  </compiler>
  <option timestep="{TIMESTEP_S}" gravity="0 0 -9.80665"/>
  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <joint type="hinge" axis="0 0 1" damping="0" armature="0"/>
    <site size="0.005" group="3"/>
    <muscle vmax="{MAX_CONTRACTION_VELOCITY:g}" fvmax="{ECCENTRIC_FORCE_MAX:g}" fpmax="{PASSIVE_FORCE_FPMAX:g}" \
lmin="{ACTIVE_LENGTH_MIN:g}" lmax="{ACTIVE_LENGTH_MAX:g}" timeconst="{_fmt(ACTIVATION_TIMECONST_S)}"/>
    <default class="bone">
      <geom type="capsule" size="{LEG_CAPSULE_RADIUS_M:g}" rgba="{RGBA["bone"]}"/>
    </default>
    <default class="wrap">
      <geom rgba="{RGBA["wrap"]}" group="3"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -2 2" dir="0 1 -1"/>
    <frame name="rig" euler="90 0 0">
{textwrap.indent(_rig(final), "      ")}
    </frame>
  </worldbody>
  <tendon>
{_tendons()}
  </tendon>
  <actuator>
{_actuators(lengthranges)}
  </actuator>
{"  <equality>" + chr(10) + _equalities() + chr(10) + "  </equality>" if final else ""}
</mujoco>
"""


def compute_lengthranges() -> dict[str, tuple[float, float]]:
    """Muscle lengthranges (m) from MuJoCo's compiler on the free-ankle, unconstrained copy."""
    model = mujoco.MjSpec.from_string(build_xml(final=False)).compile()
    return {model.actuator(i).name: (float(lo), float(hi)) for i, (lo, hi) in enumerate(model.actuator_lengthrange)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT_PATH)
    parser.add_argument("--report", action="store_true", help="print lengthranges and normalised ranges")
    args = parser.parse_args()
    lengthranges = compute_lengthranges()
    xml = build_xml(final=True, lengthranges=lengthranges)
    mujoco.MjSpec.from_string(xml).compile()  # fail here, not at load time
    args.out.write_text(xml)
    if args.report:
        for name, (lo, hi) in lengthranges.items():
            print(f"{name:14s} {lo:.4f} {hi:.4f}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
