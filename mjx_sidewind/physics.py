"""Physical parameters as traced values: what varies per episode without recompiling.

`PhysicalParams` holds every physical value that does not change the model's
structure (friction, bend limits, stop, joint friction and stiffness, the servo's
position loop, tension limit and rotor inertia, anchor geometry, loosening rate, mass,
contact softness, reel speed). Like `GaitParams` it is a NamedTuple of scalars
or arrays: batch it along a leading axis, differentiate through it. What does
change the structure (module count, pitch joints, contact pairs, posts,
solver, integrator, iterations) stays static in `RobotParams` and `SimConfig`.

`model_fields` is the one map from these values to MuJoCo model fields. It
serves both backends: on MJX it writes an `mjx.Model` per episode under
`vmap` (`mjx_model_with`, as MJX and Playground vary models per environment
with `tree_replace`), on CPU MuJoCo it writes per-episode `MjModel` copies that
run in the same `mujoco.rollout` call (`mj_models_with`). MuJoCo derives some
constants when it compiles (inverse weights from the masses and the spools' inertia);
`model_fields` rescales them exactly as a model compiled with
the new values would have them (tests/test_physical.py compares both).

`PARAMETERS` is the table of names, units, allowed ranges and sources; the
profiles (`PROFILES`) are named sets of values: "uncalibrated" (derived and
assumed values, as the simulator had them before calibration) and
"calibrated" (identified from the source's flat-ground data, `calibrate.py`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_sidewind.params import (DEFAULT_PROFILE, PROFILE_NAMES, PULLEY_INNER_DIAMETER_M,
                                  SERVO_GEAR_RATIO, SERVO_MASS_KG, SERVO_NO_LOAD_SPEED_RPM,
                                  SERVO_STALL_TORQUE_NM, Parameter, RobotParams)
from mjx_sidewind.validate import check_choice, check_range

__all__ = ["PhysicalParams", "UNCALIBRATED_CABLE_STIFFNESS", "UNCALIBRATED_SPOOL_INERTIA",
           "STALL_TENSION_N",
           "NO_LOAD_REEL_SPEED", "LOOSENING_RATE_M_PER_RAD", "parts_module_mass", "PARAMETERS",
           "UNCALIBRATED", "CALIBRATED_V1", "CALIBRATED", "PROFILES", "DEFAULT_PROFILE", "profile",
           "SERVO_RESOLUTION", "validate", "SPOOL_BODY_MASS_KG", "LINE_COMPLIANCE_M_PER_N",
           "LINE_IMPEDANCE_MIN", "LINE_IMPEDANCE_MAX", "line_solimp", "line_impedance", "line_compliance",
           "servo_gain", "back_emf_damping", "with_values", "parse_assignments", "as_dict", "batch", "stack", "FIELDS",
           "ModelIndex", "model_fields", "FRICTION_FLOOR", "mjx_model_with", "mj_models_with"]


class PhysicalParams(NamedTuple):
  """Physical values of the robot and its contacts (SI units, angles in deg). Traced."""

  ground_friction: float | np.ndarray  # Coulomb coefficient, skin on ground (and skin on skin)
  post_friction: float | np.ndarray  # Coulomb coefficient, skin on post
  yaw_limit_deg: float | np.ndarray  # mechanical bend limit of the horizontal joints, deg
  pitch_limit_deg: float | np.ndarray  # mechanical bend limit of the vertical joints, deg
  stop_timeconst: float | np.ndarray  # joint stop stiffness as a MuJoCo solref time constant, s
  stop_dampratio: float | np.ndarray  # joint stop damping ratio
  joint_friction: float | np.ndarray  # dry friction of each hinge, N m
  joint_damping: float | np.ndarray  # viscous damping of each hinge, N m s/rad
  joint_stiffness: float | np.ndarray  # bending stiffness of the skin over a hinge, N m/rad
  cable_stiffness: float | np.ndarray  # the servo's position loop at the line, N/m
  spool_inertia: float | np.ndarray  # the servo rotor's inertia seen at the line, kg
  max_tension: float | np.ndarray  # largest cable tension the servo holds, N
  anchor_angle_deg: float | np.ndarray  # phi = atan(L1 / L2), deg (model §3)
  anchor_radius: float | np.ndarray  # r = hypot(L1, L2), m (model §3)
  loosening_rate: float | np.ndarray  # l0, m/rad (model §4)
  module_mass: float | np.ndarray  # mass of one module, kg
  contact_timeconst: float | np.ndarray  # contact softness, MuJoCo solref time constant, s
  contact_dampratio: float | np.ndarray  # contact damping ratio
  reel_speed: float | np.ndarray  # largest spool surface speed, m/s
  # Free play of each cable beyond its commanded length, m: line that the spool holds but the
  # law does not ask for (knots, creep, loose wraps). 0 in every profile: the source's G = 0 is
  # "non-compliant", which free play is not (docs/body_shape.md weighs it as a mechanism).
  cable_slack: float | np.ndarray = 0.0

  @property
  def cable_lateral_offset(self):
    """L1 = r sin(phi), m."""
    xp = _namespace(self.anchor_angle_deg)
    return self.anchor_radius * xp.sin(xp.radians(self.anchor_angle_deg))

  @property
  def cable_axial_offset(self):
    """L2 = r cos(phi), m."""
    xp = _namespace(self.anchor_angle_deg)
    return self.anchor_radius * xp.cos(xp.radians(self.anchor_angle_deg))

  def total_mass(self, robot: RobotParams):
    """Mass of the robot, kg."""
    return robot.n_modules * self.module_mass


def _namespace(x):
  """jax.numpy for jax arrays and tracers, numpy for host values."""
  return jnp if isinstance(x, jax.Array) else np


# --- Uncalibrated values and their sources ---------------------------------------------
# Servo position loop: the XL430 control table's default Position P Gain 640, i.e.
# KPP = 640/128 = 5 PWM units per encoder tick (4096 ticks/rev); the PWM limit 885
# reaches full PWM (taken as stall torque) at 177 ticks = 0.2715 rad of output shaft.
_PULLEY_RADIUS_M = PULLEY_INNER_DIAMETER_M / 2
_SERVO_STIFFNESS_NM_PER_RAD = SERVO_STALL_TORQUE_NM / (177 * 2 * math.pi / 4096)
# With an inextensible ("non-elastic", model §1) line the cable is the servo loop alone.
UNCALIBRATED_CABLE_STIFFNESS = _SERVO_STIFFNESS_NM_PER_RAD / _PULLEY_RADIUS_M**2  # 228.5 kN/m
# The rotor's inertia seen at the line, J N^2 / r^2: the datasheet gives no rotor inertia;
# J = 5e-8 kg m^2 is an estimate for the cored DC motor of a servo this size (its mechanical
# time constant with the back-EMF damping of `model.back_emf_damping` is then 14 ms).
_ROTOR_INERTIA_KG_M2 = 5e-8
UNCALIBRATED_SPOOL_INERTIA = _ROTOR_INERTIA_KG_M2 * SERVO_GEAR_RATIO**2 / _PULLEY_RADIUS_M**2
STALL_TENSION_N = SERVO_STALL_TORQUE_NM / _PULLEY_RADIUS_M  # 294.7 N
NO_LOAD_REEL_SPEED = SERVO_NO_LOAD_SPEED_RPM * 2 * math.pi / 60 * _PULLEY_RADIUS_M  # 28.35 mm/s
LOOSENING_RATE_M_PER_RAD = 0.0418  # l0, model §4: a fixed design constant


def parts_module_mass(robot: RobotParams = RobotParams(), wall: float = 1.5e-3,
                      pla_density: float = 1240.0, hardware: float = 0.010,
                      skin: float = 0.010) -> float:
  """Mass of one module from its parts, kg: servo 98.2 g (datasheet), a PLA case of
  `wall` (m, assumed) over the 0.10 m x 0.075 m cylinder with end caps, pulleys,
  fasteners and line (`hardware`, kg, estimate) and the mesh skin (`skin`, kg, estimate)."""
  r, length = robot.module_radius, robot.module_length
  case = (2 * math.pi * r * length + 2 * math.pi * r**2) * wall * pla_density
  return SERVO_MASS_KG + case + hardware + skin


PARAMETERS: dict[str, Parameter] = {
    "ground_friction": Parameter("1", 0.0, 10.0, "model §1: skin on hard ground, about 0.7"),
    "post_friction": Parameter("1", 0.0, 10.0, "assumption: the ground's (no figure in the "
                               "source for skin on PVC)"),
    "yaw_limit_deg": Parameter("deg", 10.0, 90.0, "derived: just above the largest command "
                               "of model §5.3, 82.5 deg"),
    "pitch_limit_deg": Parameter("deg", 10.0, 90.0, "derived: as the yaw limit"),
    "stop_timeconst": Parameter("s", 1e-4, 1.0, "a hard stop: the smallest time constant "
                                "the 2 ms step resolves (>= 2 dt) with margin"),
    "stop_dampratio": Parameter("1", 0.01, 100.0, "MuJoCo's default (critical)"),
    "joint_friction": Parameter("N m", 0.0, 5.0, "assumption: none"),
    "joint_damping": Parameter("N m s/rad", 0.0, 10.0, "assumption: none"),
    "joint_stiffness": Parameter("N m/rad", 0.0, 10.0, "assumption: the skin does not resist "
                                 "bending"),
    "cable_stiffness": Parameter("N/m", 1e3, 3 * UNCALIBRATED_CABLE_STIFFNESS,
                                 "datasheet-derived: XL430 default position gain (640; full "
                                 "PWM at 177 ticks) over the 4.75 mm pulley; the line itself is "
                                 "inextensible. Upper: 3x that gain, below the line's stiffness "
                                 "as the step resolves it (4x: LINE_COMPLIANCE_M_PER_N)"),
    "spool_inertia": Parameter("kg", 1.0, 2000.0, "estimate: a 5e-8 kg m^2 rotor through the "
                               "257.4:1 gears at the 4.75 mm pulley (J N^2 / r^2)"),
    "max_tension": Parameter("N", 1.0, 1000.0, "datasheet: stall torque 1.4 N m / pulley "
                             "radius 4.75 mm"),
    "anchor_angle_deg": Parameter("deg", 41.25, 48.75, "derived within model §3's bounds "
                                  "(41.25, 48.75): 48 deg gives the outside cable 7.6 mm of "
                                  "moment arm at 75 deg"),
    "anchor_radius": Parameter("m", 0.005, 0.1, "derived: r = l0 (model §3), so a loosened "
                               "cable stays slack"),
    "loosening_rate": Parameter("m/rad", 0.0, 1.0, "model §4: l0 = 41.8 mm/rad, a design "
                                "constant"),
    "module_mass": Parameter("kg", 0.05, 1.0, "parts: servo 98.2 g (datasheet) + PLA case "
                             "60.3 g (1.5 mm wall, assumed) + hardware 10 g and skin 10 g "
                             "(estimates)"),
    "contact_timeconst": Parameter("s", 1e-4, 1.0, "MuJoCo's default solref (0.02 s)"),
    "contact_dampratio": Parameter("1", 0.01, 100.0, "MuJoCo's default (critical)"),
    "reel_speed": Parameter("m/s", 1e-4, 1.0, "datasheet: 57 rev/min no-load x 4.75 mm "
                            "pulley radius"),
    "cable_slack": Parameter("m", 0.0, 0.05, "assumption: none (the source's G = 0 follows "
                             "its template; docs/body_shape.md)"),
}
assert tuple(PARAMETERS) == PhysicalParams._fields

UNCALIBRATED = PhysicalParams(
    ground_friction=0.7, post_friction=0.7, yaw_limit_deg=83.0, pitch_limit_deg=83.0,
    stop_timeconst=0.005, stop_dampratio=1.0, joint_friction=0.0, joint_damping=0.0,
    joint_stiffness=0.0, cable_stiffness=UNCALIBRATED_CABLE_STIFFNESS,
    spool_inertia=UNCALIBRATED_SPOOL_INERTIA,
    max_tension=STALL_TENSION_N, anchor_angle_deg=48.0, anchor_radius=LOOSENING_RATE_M_PER_RAD,
    loosening_rate=LOOSENING_RATE_M_PER_RAD, module_mass=parts_module_mass(),
    contact_timeconst=0.02, contact_dampratio=1.0, reel_speed=NO_LOAD_REEL_SPEED)

# The first calibration (kept as the named profile "calibrated_v1"): the uncalibrated values
# with the unknowns of model §7 identified from the source's flat-ground data over ranges
# that let the servo loop soften to 40 kN/m and its tension limit fall to 100 N. Identified
# by the run in benchmarks/results/calibration_cpu_16x16.json: `calibrate --n-design 16
# --n-ic 16 --refine-iterations 1 --backend mujoco` on a 2-core CPU, dt 2 ms, 30 parameter
# sets x 7 conditions x 16 ICs; misfit 445.2 (best design point) -> 284.8 (one refinement
# step). Two values sit outside the ranges the hardware allows (docs/calibration.md).
CALIBRATED_V1 = UNCALIBRATED._replace(
    yaw_limit_deg=50.42230472182419,
    stop_timeconst=0.01926892021946349,
    joint_friction=0.05886999578268192,
    joint_stiffness=0.17026676780036817,
    anchor_angle_deg=41.67900654043851,
    cable_stiffness=40000.0,
    max_tension=100.0,
    module_mass=0.21578111861015575,
    pitch_limit_deg=50.42230472182419,
)

# The calibrated profile (the default): the unknowns identified over the ranges their
# hardware allows (calibrate.UNKNOWNS: the servo loop no softer than its default gain, the
# tension limit within 10 % of the stall tension at 11.1 V, a hard stop) against the
# source's whole flat sweep and the wavelength per commanded wave (docs/calibration.md).
# Identified by benchmarks/results/calibration_cpu_64x2.json: `calibrate --n-design 64
# --n-ic 2 --refine-iterations 2 --backend mujoco` on a 2-core CPU, dt 2 ms, 78 parameter
# sets x 9 conditions x 2 ICs; misfit 208.4 (the best design point; the refinement's step
# did not lower it), against 268.1 of "calibrated_v1" under the same objective.
CALIBRATED = UNCALIBRATED._replace(
    yaw_limit_deg=57.64468385092914,
    pitch_limit_deg=57.64468385092914,
    stop_timeconst=0.009520827047526836,
    joint_friction=0.13037465307861568,
    joint_stiffness=0.2975634327158332,
    anchor_angle_deg=47.83839880255982,
    cable_stiffness=341223.5393281617,
    max_tension=266.8258922272607,
    module_mass=0.165705701187253,
)

PROFILES = {"uncalibrated": UNCALIBRATED, "calibrated": CALIBRATED,
            "calibrated_v1": CALIBRATED_V1}
assert tuple(PROFILES) == PROFILE_NAMES and DEFAULT_PROFILE in PROFILES


def profile(name: str | None = None) -> PhysicalParams:
  """The named profile's values (default: DEFAULT_PROFILE)."""
  name = DEFAULT_PROFILE if name is None else name
  check_choice("profile", name, tuple(PROFILES))
  return PROFILES[name]


# Largest sqrt(cable_stiffness / spool_inertia) x dt that `validate` accepts: the servo loop's
# period is then at least 4 pi steps (the defaults run at 0.1 at 2 ms).
SERVO_RESOLUTION = 0.5


def validate(p: PhysicalParams, robot: RobotParams = RobotParams(), dt: float | None = None
             ) -> PhysicalParams:
  """Checks concrete (host) values, scalars or arrays, against PARAMETERS and the geometry;
  returns `p` with float fields. Raises ValueError naming the field and its range."""
  out = {}
  for name, spec in PARAMETERS.items():
    values = np.asarray(getattr(p, name), dtype=float)
    bad = ~np.isfinite(values) | (values < spec.low) | (values > spec.high)
    if np.any(bad):
      shown = values if values.ndim == 0 else values[bad][0]
      raise ValueError(f"{name} = {float(shown):g} is outside the allowed range "
                       f"[{spec.low:g}, {spec.high:g}] {spec.unit}")
    out[name] = float(values) if values.ndim == 0 else values
  p = PhysicalParams(**out)
  l1 = np.asarray(p.cable_lateral_offset)
  l2 = np.asarray(p.cable_axial_offset)
  if np.any(l1 > robot.module_radius):
    raise ValueError(f"anchor_radius x sin(anchor_angle_deg) = L1 = {float(np.max(l1)):.4g} m "
                     f"must fit inside the module radius {robot.module_radius:g} m")
  if np.any(l2 > robot.pitch / 2):
    raise ValueError(f"anchor_radius x cos(anchor_angle_deg) = L2 = {float(np.max(l2)):.4g} m "
                     f"must be at most half the module pitch, {robot.pitch / 2:.4g} m")
  if dt is not None:
    for name in ("stop_timeconst", "contact_timeconst"):
      if np.any(np.asarray(getattr(p, name)) < 2 * dt):
        raise ValueError(f"{name} = {float(np.min(getattr(p, name))):g} s must be at least "
                         f"2 * dt = {2 * dt:g} s for MuJoCo to resolve it")
    # The servo loop acts on the spool's inertia alone while its line is slack: its natural
    # frequency sqrt(kp / m) must be resolved by the step, kp the gain of a line at its full
    # compliance (`servo_gain`), the largest any line gets.
    gain = servo_gain(np.asarray(p.cable_stiffness), LINE_COMPLIANCE_M_PER_N)
    omega_dt = np.sqrt(gain / np.asarray(p.spool_inertia)) * dt
    if np.any(omega_dt > SERVO_RESOLUTION):
      worst = int(np.argmax(np.broadcast_to(omega_dt, np.broadcast(omega_dt).shape).ravel()))
      kp = float(np.ravel(np.broadcast_to(p.cable_stiffness, np.shape(omega_dt)))[worst])
      need = float(servo_gain(kp, LINE_COMPLIANCE_M_PER_N)) * (dt / SERVO_RESOLUTION) ** 2
      raise ValueError(f"spool_inertia must be at least {need:.4g} kg at dt = {dt:g} s with "
                       f"cable_stiffness = {kp:g} N/m, for the step to resolve the servo loop "
                       f"on its spool (its gain x (dt / {SERVO_RESOLUTION:g})^2)")
  return p


def with_values(p: PhysicalParams, values: Mapping[str, float]) -> PhysicalParams:
  """`p` with the named fields replaced; unknown names list the known ones."""
  unknown = [k for k in values if k not in PARAMETERS]
  if unknown:
    raise ValueError(f"unknown physical parameter {unknown[0]!r} (known: "
                     f"{', '.join(PARAMETERS)})")
  return validate(p._replace(**{k: values[k] for k in values}))


def parse_assignments(items: Iterable[str], flag: str = "--set") -> dict[str, float]:
  """`NAME=VALUE` strings (the command line's --set, or `flag`) as {name: float}."""
  out = {}
  for item in items:
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or not name:
      raise ValueError(f"{flag} {item!r}: expected NAME=VALUE, e.g. {flag} yaw_limit_deg=60")
    if name not in PARAMETERS:
      raise ValueError(f"{flag} {name}: unknown physical parameter (known: "
                       f"{', '.join(PARAMETERS)})")
    try:
      value = float(text)
    except ValueError:
      raise ValueError(f"{flag} {name}={text!r}: the value must be a number") from None
    spec = PARAMETERS[name]
    check_range(f"{flag} {name}", value, spec.low, spec.high)
    out[name] = value
  return out


def as_dict(p: PhysicalParams) -> dict[str, float]:
  """Host scalar values as a JSON-ready dict."""
  return {k: float(v) for k, v in p._asdict().items()}


def batch(p: PhysicalParams, n: int, dtype=np.float64) -> PhysicalParams:
  """Every field broadcast to shape (n,), host arrays (float64 keeps CPU MuJoCo's models
  exact; the device backends compute in JAX's default float)."""
  return PhysicalParams(*(np.broadcast_to(np.asarray(x, dtype), (n,)).copy() for x in p))


def stack(items: list[PhysicalParams], dtype=np.float64) -> PhysicalParams:
  """A list of host parameter sets as one batch (leading axis)."""
  return PhysicalParams(*(np.asarray([float(getattr(q, f)) for q in items], dtype)
                          for f in PhysicalParams._fields))


# --- the servo's spool ------------------------------------------------------------------
# Mass of a spool body, kg: a slide joint needs a body of positive mass; the spool's inertia
# at the line is its joint's armature (`spool_inertia`), and this is negligible beside it.
SPOOL_BODY_MASS_KG = 1e-3


# The line is inextensible (model §1); MuJoCo holds it as a one-sided tendon-length constraint
# whose time constant is the step's resolvable limit (`model.line_solref`, 2 dt) and whose
# static compliance is then (1 - d) d (2 dt)^2 w, N per m of stretch: d its impedance (solimp),
# w the constraint's mobility at qpos0 (tendon_invweight0, 1/kg; MuJoCo's regularizer is
# (1 - d) / d w, its stiffness 1 / (d 2 dt)^2). Each line gets the impedance that makes this
# compliance LINE_COMPLIANCE_M_PER_N, a line four times stiffer than the datasheet's servo
# loop, and the servo's gain on the spool is raised by it (`servo_gain`), so the cable, servo
# and line in series, is as stiff as `cable_stiffness` at every step. Impedances stay in
# [LINE_IMPEDANCE_MIN, LINE_IMPEDANCE_MAX]: MuJoCo's default upper value, at which a heavy
# joint's line is already stiffer, and MuJoCo's largest.
LINE_COMPLIANCE_M_PER_N = 0.25 / UNCALIBRATED_CABLE_STIFFNESS
LINE_IMPEDANCE_MIN, LINE_IMPEDANCE_MAX = 0.95, 0.9999
# A line's solimp beyond its impedance: MuJoCo's defaults (width 1 mm, midpoint 0.5, power 2),
# with dmin = dmax the impedance is the same at every stretch.
_LINE_SOLIMP_TAIL = (0.001, 0.5, 2.0)


def line_solimp(d):
  """The solimp rows (..., 5) of lines of impedance d (numpy or jax)."""
  xp = _namespace(d)
  tail = [xp.full_like(d, x) for x in _LINE_SOLIMP_TAIL]
  return xp.stack([d, d, *tail], axis=-1)


def line_impedance(invweight, dt: float):
  """The impedance d of each line (numpy or jax): the root near 1 of (1 - d) d (2 dt)^2
  invweight = LINE_COMPLIANCE_M_PER_N, within the bounds above."""
  xp = _namespace(invweight)
  x = LINE_COMPLIANCE_M_PER_N / ((2 * dt) ** 2 * invweight)
  root = (1 + xp.sqrt(xp.maximum(1 - 4 * x, 0.0))) / 2
  return xp.clip(root, LINE_IMPEDANCE_MIN, LINE_IMPEDANCE_MAX)


def line_compliance(invweight, dt: float):
  """Each line's static compliance at its `line_impedance`, m/N (numpy or jax)."""
  d = line_impedance(invweight, dt)
  return (1 - d) * d * (2 * dt) ** 2 * invweight


def servo_gain(cable_stiffness, compliance):
  """The servo loop's gain on the spool, N/m, that puts the cable (servo and line in
  series) at `cable_stiffness` over a line of `compliance` (m/N)."""
  return 1 / (1 / cable_stiffness - compliance)


def back_emf_damping(p: PhysicalParams):
  """The motor's back-EMF seen at the line, N s/m: the slope of its speed-torque line, from
  the tension limit at rest to no force at the no-load reel speed (numpy or jax)."""
  return p.max_tension / p.reel_speed


# --- the map onto MuJoCo's model fields -------------------------------------------------
FIELDS = ("pair_friction", "pair_solref", "jnt_range", "jnt_solref", "jnt_stiffness",
          "dof_frictionloss", "dof_damping", "dof_armature", "site_pos", "actuator_gainprm",
          "actuator_biasprm", "actuator_forcerange", "body_mass", "body_inertia",
          "body_subtreemass", "body_invweight0", "dof_invweight0", "tendon_invweight0",
          "tendon_solimp_lim")


@dataclasses.dataclass(frozen=True)
class ModelIndex:
  """Where each physical value sits in one compiled model (numpy, static)."""

  base: dict  # FIELDS -> the compiled model's arrays
  base_mass: float  # module mass the model was compiled with, kg
  base_l1: float  # L1 the model was compiled with, m
  base_spool_inertia: float  # spool inertia the model was compiled with, kg
  dt: float  # the model's time step, s
  ground_pair: np.ndarray  # (npair,) bool
  post_pair: np.ndarray
  hinge_jnt: np.ndarray  # (njnt,) bool
  yaw_jnt: np.ndarray  # (njnt,) bool
  hinge_dof: np.ndarray  # (nv,) bool
  spool_dof: np.ndarray  # (nv,) bool
  module_body: np.ndarray  # (nbody,) bool
  site_centre: np.ndarray  # (nsite, 3): cable site position without its L1, L2 offsets
  site_axial: np.ndarray  # (nsite, 3): unit direction of the L2 offset (0 for other sites)
  site_lateral: np.ndarray  # (nsite, 3): unit direction of the L1 offset
  cable_site: np.ndarray  # (nsite,) bool


def model_fields(idx: ModelIndex, p: PhysicalParams, xp=np) -> dict:
  """The model fields (FIELDS) that carry `p`, from the index's compiled arrays.

  `xp` is numpy (CPU MuJoCo models) or jax.numpy (MJX, traced and batched under vmap).
  Derived constants follow MuJoCo's compiler: inverse weights scale as 1 / mass (masses
  and inertias scale together) and as 1 / (body mass + armature) for a spool, a cable's
  as L1^2 / mass for its span plus its spool's. Every derived value is the compiled one
  times ratios of new to compiled values, so unchanged values reproduce it bit for bit.
  """
  b = idx.base
  f = lambda x: xp.asarray(x, dtype=xp.asarray(p.module_mass).dtype)  # noqa: E731
  out = {}
  pair_mu = xp.where(idx.post_pair, p.post_friction, p.ground_friction)
  friction = f(b["pair_friction"])
  out["pair_friction"] = xp.concatenate([xp.stack([pair_mu, pair_mu], axis=-1),
                                         friction[:, 2:]], axis=-1)
  out["pair_solref"] = xp.stack([xp.broadcast_to(p.contact_timeconst, idx.ground_pair.shape),
                                 xp.broadcast_to(p.contact_dampratio, idx.ground_pair.shape)],
                                axis=-1) * f(1.0)
  limit = xp.radians(xp.where(idx.yaw_jnt, p.yaw_limit_deg, p.pitch_limit_deg))
  out["jnt_range"] = xp.where(idx.hinge_jnt[:, None], xp.stack([-limit, limit], axis=-1),
                              f(b["jnt_range"]))
  stop = xp.stack([xp.broadcast_to(p.stop_timeconst, idx.hinge_jnt.shape),
                   xp.broadcast_to(p.stop_dampratio, idx.hinge_jnt.shape)], axis=-1)
  out["jnt_solref"] = xp.where(idx.hinge_jnt[:, None], stop, f(b["jnt_solref"]))
  out["jnt_stiffness"] = xp.where(idx.hinge_jnt, p.joint_stiffness, f(b["jnt_stiffness"]))
  out["dof_frictionloss"] = xp.where(idx.hinge_dof, p.joint_friction, f(b["dof_frictionloss"]))
  out["dof_damping"] = xp.where(idx.hinge_dof, p.joint_damping,
                                xp.where(idx.spool_dof, back_emf_damping(p), f(b["dof_damping"])))
  out["dof_armature"] = xp.where(idx.spool_dof, p.spool_inertia, f(b["dof_armature"]))
  l1, l2 = p.cable_lateral_offset, p.cable_axial_offset
  cable = f(idx.site_centre) + l2 * f(idx.site_axial) + l1 * f(idx.site_lateral)
  out["site_pos"] = xp.where(idx.cable_site[:, None], cable, f(b["site_pos"]))

  limit_n = p.max_tension * xp.ones(b["actuator_forcerange"].shape[0])
  out["actuator_forcerange"] = xp.stack([-limit_n, limit_n], axis=-1)

  mass_ratio = p.module_mass / idx.base_mass
  l1_ratio2 = (l1 / idx.base_l1) ** 2
  # A spool's mobility along its line: 1 / (its body's mass + armature), compiled and new.
  spool_ratio = (SPOOL_BODY_MASS_KG + idx.base_spool_inertia) / (SPOOL_BODY_MASS_KG
                                                                   + p.spool_inertia)
  out["body_mass"] = xp.where(idx.module_body, p.module_mass, f(b["body_mass"]))
  out["body_inertia"] = f(b["body_inertia"]) * xp.where(idx.module_body, mass_ratio, 1.0)[:, None]
  # The world's subtree holds the robot, the spools and the (unchanged) posts; a module's,
  # modules.
  subtree = f(b["body_subtreemass"])
  robot_mass = float(np.sum(b["body_mass"][idx.module_body]))
  world = xp.arange(subtree.shape[0]) == 0
  out["body_subtreemass"] = xp.where(idx.module_body, subtree * mass_ratio,
                                     xp.where(world, subtree + robot_mass * (mass_ratio - 1),
                                              subtree))
  # MuJoCo's body and dof inverse weights leave armature out (a spool's stay 1 / its body's
  # mass); the tendon's below take it in.
  out["body_invweight0"] = (f(b["body_invweight0"])
                            * xp.where(idx.module_body, 1.0 / mass_ratio, 1.0)[:, None])
  out["dof_invweight0"] = f(b["dof_invweight0"]) * xp.where(idx.spool_dof, 1.0,
                                                             1.0 / mass_ratio)
  # A cable's J M^-1 J^T at qpos0: its span's (through the robot) plus its spool's (a tree
  # of its own, unit lever arm).
  spool_part = 1.0 / (SPOOL_BODY_MASS_KG + idx.base_spool_inertia)
  invweight = ((f(b["tendon_invweight0"]) - spool_part) * l1_ratio2 / mass_ratio
               + spool_part * spool_ratio)
  out["tendon_invweight0"] = invweight
  # Each line's impedance and the servo gain that leaves the cable at cable_stiffness (the
  # tendons and the actuators share one order: cable (k, side)).
  d = line_impedance(invweight, idx.dt)
  out["tendon_solimp_lim"] = line_solimp(d)
  kp = servo_gain(p.cable_stiffness, line_compliance(invweight, idx.dt))
  gain, bias = f(b["actuator_gainprm"]), f(b["actuator_biasprm"])
  out["actuator_gainprm"] = xp.concatenate([kp[:, None], gain[:, 1:]], axis=-1)
  out["actuator_biasprm"] = xp.concatenate([bias[:, :1], -kp[:, None], bias[:, 2:]], axis=-1)
  return out


# Hinge friction of a device model is at least this, N m. MJX decides at put_model which
# dofs have friction rows, so every hinge needs one for per-episode values; and MJX's
# solver treats a row of zero friction as a velocity lock (its linear branches need
# frictionloss > 0), where C MuJoCo has no row. A row's force is bounded by its
# friction, so 1e-9 N m is inert.
FRICTION_FLOOR = 1e-9


def mjx_model_with(mjx_model, idx: ModelIndex, p: PhysicalParams):
  """The mjx.Model carrying `p` (jit-able; batched fields under vmap)."""
  fields = model_fields(idx, p, jnp)
  fields["dof_frictionloss"] = jnp.where(
      idx.hinge_dof, jnp.maximum(fields["dof_frictionloss"], FRICTION_FLOOR),
      fields["dof_frictionloss"])
  return mjx_model.tree_replace({k: v.astype(getattr(mjx_model, k).dtype)
                                 for k, v in fields.items()})


def mj_models_with(m: mujoco.MjModel, base: PhysicalParams, idx: ModelIndex,
                   p: PhysicalParams) -> list:
  """One MjModel per episode of a host batch `p` (leading axis), for `mujoco.rollout`: `m`
  itself (compiled with `base`) where an episode's values equal `base`, else a copy
  carrying them. Each episode's model depends on its own values only."""
  n = int(np.shape(p.module_mass)[0])
  models = []
  for e in range(n):
    one = PhysicalParams(*(np.float64(np.asarray(x)[e]) for x in p))
    if all(a == float(b) for a, b in zip(one, base)):
      models.append(m)
      continue
    copy_ = copy.copy(m)
    for k, v in model_fields(idx, one, np).items():
      getattr(copy_, k)[...] = v
    models.append(copy_)
  return models
