"""Physical and numerical parameters of the robot, its gait and the simulation.

Every default here names its source: the robot's design (model §1-4, restated
from the source robot), a maker's datasheet, geometry derived from those, or an
assumption of ours. Assumptions are marked as such; each is a parameter so a
user with a measurement can replace it.

Three kinds of parameter live here (the fourth, `physics.PhysicalParams`, holds the
physical values: friction, limits, cables, masses; traced like the gait):
  * `RobotParams`  (frozen dataclass, static): the robot's structure. Changing it
    rebuilds the MuJoCo model and recompiles.
  * `SimConfig`    (frozen dataclass, static): time step, solver, scene shape.
    Changing it recompiles.
  * `GaitParams`   (NamedTuple of arrays, traced): the gait template and the
    compliance G. Changing its values never recompiles; it can be batched with
    `jax.vmap` and differentiated.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from mjx_sidewind.validate import check_choice, check_int_range, check_range

__all__ = ["SERVO_STALL_TORQUE_NM", "SERVO_NO_LOAD_SPEED_RPM", "SERVO_MASS_KG", "SERVO_GEAR_RATIO",
           "PULLEY_INNER_DIAMETER_M", "HORIZONTAL", "VERTICAL", "PHASE_REFERENCES", "CONE_TYPES",
           "INTEGRATORS", "SOLVERS", "RobotParams", "MIN_ITERATIONS", "MAX_DT", "SimConfig", "GaitParams",
           "REFERENCE_AMP_H_DEG", "REFERENCE_XI_H", "REFERENCE_AMP_V_DEG", "REFERENCE_XI_V",
           "REEL_SPEED_MARGIN", "G_MAX", "DROOP_RATIO_MAX", "FREQUENCY_MAX_HZ",
           "ASYMMETRIC_DROOP_RATIO", "AMP_MAX_DEG", "Parameter", "GAIT_PARAMETERS", "SWEPT_GAIT",
           "SCENE_PARAMETERS", "gait_from_values", "gait_values", "VERTICAL_STRATEGIES",
           "PROFILE_NAMES", "DEFAULT_PROFILE",
           "vertical_strategy", "validate_gait"]

# --- Servo: DYNAMIXEL 2XL430-W250-T datasheet, per axis at 11.1 V (model §1). ---
SERVO_STALL_TORQUE_NM = 1.4
SERVO_NO_LOAD_SPEED_RPM = 57.0
SERVO_MASS_KG = 0.0982  # the dual unit, both axes
SERVO_GEAR_RATIO = 257.4
PULLEY_INNER_DIAMETER_M = 0.0095  # model §1

HORIZONTAL, VERTICAL = "yaw", "pitch"
PHASE_REFERENCES = ("plane_index", "body_position")
CONE_TYPES = ("pyramidal", "elliptic")
INTEGRATORS = ("implicitfast", "euler")
SOLVERS = ("newton", "cg")


@dataclasses.dataclass(frozen=True)
class RobotParams:
  """The robot's structure (SI units): module count, size and layout, posts, self-contact.
  Static: changing it rebuilds the model. Its physical values are `PhysicalParams`.
  """

  n_modules: int = 12  # model §1
  module_length: float = 0.100  # m, model §1 (capsule tip to tip)
  module_diameter: float = 0.075  # m, model §1
  body_length: float = 1.31  # m, model §1; module pitch = body_length / n_modules
  pitch_joints: tuple[int, ...] = (3, 6, 9)  # joints bending vertically, model §1

  # Posts (PVC pipes, model §5.2).
  post_diameter: float = 0.05  # m, model §5.2
  post_height: float = 0.30  # m, taller than the body can lift; assumption
  # Self-contact between modules at least this many links apart along the
  # chain. Modules 1 or 2 apart cannot touch inside the joint range (checked in
  # tests/test_model.py); 3 or more apart can when the body coils.
  self_contact: bool = True
  self_contact_min_separation: int = 3
  # Leave out the self-contact pairs that cannot touch at any bend up to the largest limit an
  # episode may be given plus a margin (`model.self_contact_pairs`): they never make a
  # contact, and MJX would step their contact slots and constraint rows regardless.
  self_contact_culling: bool = True

  def __post_init__(self):
    check_int_range("n_modules", self.n_modules, 3, 64)
    check_range("module_length", self.module_length, 1e-3, 1.0)
    check_range("module_diameter", self.module_diameter, 1e-3, 1.0)
    check_range("body_length", self.body_length, self.n_modules * self.module_length, 100.0)
    for j in self.pitch_joints:
      check_int_range("pitch_joints[]", j, 1, self.n_joints)
    for name in ("post_diameter", "post_height"):
      check_range(name, getattr(self, name), 0.0, math.inf, low_inclusive=False)
    check_int_range("self_contact_min_separation", self.self_contact_min_separation, 2,
                    self.n_modules)

  # --- derived quantities -------------------------------------------------
  @property
  def n_joints(self) -> int:
    return self.n_modules - 1

  @property
  def pitch(self) -> float:
    """Hinge-to-hinge module pitch, m."""
    return self.body_length / self.n_modules

  @property
  def module_radius(self) -> float:
    return self.module_diameter / 2

  @property
  def capsule_half_length(self) -> float:
    """Half-length of a module capsule's axis (its length less the end caps), m."""
    return max(self.module_length / 2 - self.module_radius, 1e-4)

  @property
  def joint_planes(self) -> tuple[str, ...]:
    """Bending plane of joints 1..n_joints, head to tail."""
    return tuple(VERTICAL if j in self.pitch_joints else HORIZONTAL
                 for j in range(1, self.n_joints + 1))

  def plane_joint_ids(self, plane: str) -> np.ndarray:
    """0-based indices of the joints that bend in `plane`, head to tail."""
    return np.array([i for i, p in enumerate(self.joint_planes) if p == plane], dtype=np.int32)


# Fewest Newton iterations SimConfig takes: with 1 or 2 every flat-ground episode of the
# reference gait went unstable at dt 2 ms (CPU MuJoCo, G 0-1.5), with 3 none did but the speed
# was 8-23 % off a converged solve (docs/numerics.md). So MJX's one-iteration solver, the only
# one `jax.grad` passes (its iterations loop otherwise), is not offered: reverse mode does
# not run on this model; forward mode does.
MIN_ITERATIONS = 4
# Largest time step a sweep or `run` may take, s: against dt 0.25 ms on the default profile
# (CPU MuJoCo, benchmarks/results/cable_formulation_servo_spool.json), 2 and 3 ms keep the
# flat-ground speed within 2.2 and 3.5 % and post-row traversals 0.19 and 0.49 cycles apart
# on average, without a common bias at 3 ms; 4 ms stays stable, but every G's traversals
# come 0.5-0.74 cycles early, two to three times the cross-check's 0.25-cycle margin.
MAX_DT = 0.003


@dataclasses.dataclass(frozen=True)
class SimConfig:
  """Numerical and controller settings; static (changing any recompiles).

  Defaults are justified in docs/numerics.md from measurements in
  benchmarks/stability.py.
  """

  dt: float = 0.002  # s, physics and control step
  integrator: str = "implicitfast"
  solver: str = "newton"
  # 8 Newton iterations at most (the solver stops earlier once converged): the cables' lines
  # are stiff constraints, and 4 left the flat-ground speed 2-3 % from a converged solve at
  # 2 ms (CPU MuJoCo; 8 and 16 agree to 0.1 %); fewer than MIN_ITERATIONS are refused.
  iterations: int = 8
  # 4 line-search steps: on 4096 settled post-row states qacc equals a converged solve's
  # (p95 relative error 0.0, as with 8) and the H200 step takes 8.4 instead of 9.8 ms
  # (benchmarks/results/profile_NVIDIA_H200_posts.json).
  ls_iterations: int = 4
  cone: str = "pyramidal"
  n_posts: int = 5  # posts per environment when the scene has posts
  matmul_precision: str = "highest"
  # Where each joint sits on its wave (model §2 leaves it open; gait.wave_coordinate).
  # "body_position" keeps the two waves a quarter period apart at every point
  # of the body; "plane_index" (j/N within each plane) lets the vertical wave
  # drift up to 65 deg from that relation by joint 9. docs/model_values.md ("Why the
  # robot sidewinds at the reference gait") gives the measured difference.
  phase_reference: str = "body_position"
  # MuJoCo Warp (backend "warp") holds contacts in fixed buffers: this many per
  # environment, pooled over the batch, and as many constraint rows per environment as
  # joint limits plus these contacts need. 48 = a body lying flat (12 capsules x 2 ground
  # contacts) plus one contact per module with a post and with another module; CPU
  # MuJoCo measured at most 7 contacts (30 rows) over 8 post-row episodes of 10 cycles at
  # 0.60-0.80 m and G 0-1. An environment past its rows, or a batch past its contacts,
  # is reported unstable.
  warp_contacts_per_env: int = 48

  def __post_init__(self):
    check_range("dt", self.dt, 0.0, 0.05, low_inclusive=False)
    check_choice("integrator", self.integrator, INTEGRATORS)
    check_choice("solver", self.solver, SOLVERS)
    check_int_range("iterations", self.iterations, MIN_ITERATIONS, 100)
    check_int_range("ls_iterations", self.ls_iterations, 1, 100)
    check_choice("cone", self.cone, CONE_TYPES)
    check_int_range("n_posts", self.n_posts, 0, 64)
    check_choice("matmul_precision", self.matmul_precision, ("default", "high", "highest"))
    check_choice("phase_reference", self.phase_reference, PHASE_REFERENCES)
    check_int_range("warp_contacts_per_env", self.warp_contacts_per_env, 1, 4096)


class GaitParams(NamedTuple):
  """Gait template and compliance (model §2, §4). Traced: batch and differentiate freely.

  Angles in rad, frequencies in cycles per body (xi) and Hz (omega).
  """

  amp_h: float | np.ndarray  # A_H, rad
  xi_h: float | np.ndarray  # waves per body, horizontal
  amp_v: float | np.ndarray  # A_V, rad
  xi_v: float | np.ndarray  # waves per body, vertical
  omega: float | np.ndarray  # temporal frequency, Hz
  G: float | np.ndarray  # generalized compliance of horizontal joints
  G_v: float | np.ndarray  # compliance of vertical joints (source: 0)
  # Vertical compliance strategy (`gait.VERTICAL_STRATEGIES`): looseness toward a flatter
  # vertical bend over that toward a larger one (1: the source's law), and the share of
  # G_v withheld while the template lifts a joint's module (0: none, 1: all).
  droop_ratio: float | np.ndarray = 1.0
  vertical_phased: float | np.ndarray = 0.0
  phase0: float | np.ndarray = 0.0  # starting phase of the gait, rad


# model §2 reference gait. omega: the fastest the spool can follow, with margin;
# derivation in `mjx_sidewind.gait.max_cable_rate_per_hz` and docs/model_values.md.
REFERENCE_AMP_H_DEG = 75.0
REFERENCE_XI_H = 1.0
REFERENCE_AMP_V_DEG = 25.0
REFERENCE_XI_V = 1.0
# Fraction of the no-load reel speed the reference gait may demand at its
# peak; the rest is headroom for the servo slowing under load. Assumption.
REEL_SPEED_MARGIN = 0.8
G_MAX = 3.0  # largest compliance accepted; model §5 sweeps go to 1.5.
# The physical profiles' names (`physics.PROFILES`, which asserts them) and the default's,
# here so that the command line's help names them without loading jax or MuJoCo.
PROFILE_NAMES = ("uncalibrated", "calibrated", "calibrated_v1")
DEFAULT_PROFILE = "calibrated"
DROOP_RATIO_MAX = 4.0  # droop looseness up to 4 x G_v: beyond G_MAX for any G_v > 0.75
FREQUENCY_MAX_HZ = 2.0
ASYMMETRIC_DROOP_RATIO = 0.75  # the "asymmetric" strategy's default droop_ratio: assumption


# Largest amplitude accepted: the outside cable's moment arm r sin(phi - |alpha|/2)
# vanishes at |alpha| = 2 phi >= 82.5 deg (model §3), and no bend limit exceeds 90 deg.
AMP_MAX_DEG = 90.0


@dataclasses.dataclass(frozen=True)
class Parameter:
  """One row of a parameter table: what validation, sweep files, the command line and tuning
  read about a parameter, in the table's units."""

  unit: str
  low: float  # allowed range
  high: float
  source: str  # where the default (or the range) comes from
  label: str = ""  # long name (datasets); the table key where empty
  default: float | None = None  # None: from elsewhere (a profile, a derivation)
  low_inclusive: bool = True  # the high end is always inclusive
  field: str | None = None  # the `GaitParams` field it sets (gait parameters)
  scale: float = 1.0  # the field's value = the table's value x scale (deg -> rad)
  tune: tuple[float, float] | None = None  # tuning box (`tune`), table units

  def range_text(self, scale: float = 1.0) -> str:
    """"[low, high] unit" (or "(low, high]"), the bounds times `scale`."""
    unit = "" if self.unit == "1" else f" {self.unit}"
    return (f"{'[' if self.low_inclusive else '('}{self.low * scale:g}, "
            f"{self.high * scale:g}]{unit}")

  def check(self, name: str, value) -> float:
    """`value` as a float if it is a number inside the range, else ValueError naming
    `name` and the range (`validate.check_range`)."""
    return check_range(name, value, self.low, self.high, low_inclusive=self.low_inclusive)

  def contains(self, values, scale: float = 1.0) -> np.ndarray:
    """Whether each value (the table's units times `scale`) is finite and in range."""
    x = np.asarray(values, dtype=float)
    low = x >= self.low * scale if self.low_inclusive else x > self.low * scale
    return np.isfinite(x) & low & (x <= self.high * scale)


_DEG = math.pi / 180  # np.radians's factor
# The gait's parameters in the units sweep files and the command line use (degrees for
# amplitudes); `gait_from_values` maps them onto `GaitParams`. omega's default is derived
# (`gait.trackable_frequency`). `tune` is the box gradient tuning searches, inside the
# allowed range: A_H up to 82.5 deg (model §3: the outside cable's moment arm vanishes at
# 2 phi = 82.5 deg), G up to model §5's sweep range (1.5); the other ends bracket the
# reference gait (assumption).
GAIT_PARAMETERS = {
    "G": Parameter("1", 0.0, G_MAX, "model §4 (0: rigid); range: G_MAX", "compliance G", 0.0,
                   field="G", tune=(0.0, 1.5)),
    "G_v": Parameter("1", 0.0, G_MAX, "model §4: the source leaves vertical joints rigid",
                     "vertical compliance G_v", 0.0, field="G_v", tune=(0.0, 1.0)),
    "droop_ratio": Parameter("1", 0.0, DROOP_RATIO_MAX,
                             "1: model §4's law (VERTICAL_STRATEGIES)",
                             "vertical looseness toward drooping / G_v", 1.0,
                             field="droop_ratio"),
    "vertical_phased": Parameter("1", 0.0, 1.0, "0: model §4's law (VERTICAL_STRATEGIES)",
                                 "share of G_v withheld while the template lifts", 0.0,
                                 field="vertical_phased"),
    "amp_h_deg": Parameter("deg", 0.0, AMP_MAX_DEG, "model §2 reference gait; range: AMP_MAX_DEG",
                           "horizontal amplitude A_H", REFERENCE_AMP_H_DEG, field="amp_h",
                           scale=_DEG, tune=(20.0, 82.5)),
    "xi_h": Parameter("1", 0.0, 10.0, "model §2 reference gait", "horizontal waves per body xi_H",
                      REFERENCE_XI_H, low_inclusive=False, field="xi_h", tune=(0.5, 1.5)),
    "amp_v_deg": Parameter("deg", 0.0, AMP_MAX_DEG, "model §2 reference gait; range: AMP_MAX_DEG",
                           "vertical amplitude A_V", REFERENCE_AMP_V_DEG, field="amp_v",
                           scale=_DEG, tune=(5.0, 40.0)),
    "xi_v": Parameter("1", 0.0, 10.0, "model §2 reference gait", "vertical waves per body xi_V",
                      REFERENCE_XI_V, low_inclusive=False, field="xi_v"),
    "omega": Parameter("Hz", 0.0, FREQUENCY_MAX_HZ, "derived: the fastest the servo tracks "
                       "(gait.trackable_frequency)", "gait frequency", None, low_inclusive=False,
                       field="omega", tune=(0.02, 0.1)),
}
# The gait values of a sweep's cells (all but omega, which a sweep shares).
SWEPT_GAIT = tuple(k for k in GAIT_PARAMETERS if k != "omega")
# Scene parameters of the post row.
SCENE_PARAMETERS = {
    "spacing": Parameter("m", 0.1, 5.0, "model §5.2: 0.70 m is the source's spacing",
                         "post spacing", 0.70),
}


def gait_from_values(values, omega, phase0=0.0) -> GaitParams:
  """The `GaitParams` of gait values in GAIT_PARAMETERS's units (degrees for amplitudes),
  floats or arrays; a parameter not given takes its default."""
  fields = {}
  for name, p in GAIT_PARAMETERS.items():
    if name != "omega":
      value = values.get(name, p.default)
      fields[p.field] = value * p.scale if p.scale != 1.0 else value
  return GaitParams(**fields, omega=omega, phase0=phase0)


def gait_values(gait: GaitParams) -> dict[str, float]:
  """A (host) gait's values in the command line's units, the unit in each key where it has
  one: GAIT_PARAMETERS's names (amp_h_deg, xi_h, G, ...; omega as omega_hz) and phase0_rad.
  `gait_from_values` maps them back."""
  out = {}
  for name, p in GAIT_PARAMETERS.items():
    key = f"{name}_{p.unit.lower()}" if p.unit not in ("1", "deg") else name
    out[key] = float(getattr(gait, p.field)) / p.scale
  return dict(out, phase0_rad=float(gait.phase0))


# Vertical compliance strategies (`GaitParams` fields they set; G_v sets the looseness):
#   source      the source's law on the vertical joints (model §4 with G_v)
#   one_sided   outside cable loosened by G_v, inside cable exact: a vertical joint may be
#               pushed to a larger bend (its lifted segments lifted further), never flatter
#               than commanded (never drooping)
#   asymmetric  separate looseness toward lifting (G_v) and drooping (droop_ratio x G_v); a
#               looseness up to 0.5 keeps a cable exact on its inside side (model §4 at
#               G = 0.5 loosens the outside cable only), so it differs from one_sided only
#               where droop_ratio x G_v > 0.5
#   phased      the source's law while the template rests both of the joint's modules on
#               the ground, exact lengths while it lifts one of them
VERTICAL_STRATEGIES = {"source": (1.0, 0.0), "one_sided": (0.0, 0.0),
                       "asymmetric": (None, 0.0), "phased": (1.0, 1.0)}


def vertical_strategy(name: str, droop_ratio: float = ASYMMETRIC_DROOP_RATIO
                      ) -> dict[str, float]:
  """The `GaitParams` fields (droop_ratio, vertical_phased) of a vertical compliance
  strategy (`VERTICAL_STRATEGIES`; the rules: `gait.commanded_lengths`); `droop_ratio`
  is used by "asymmetric" only."""
  if name not in VERTICAL_STRATEGIES:
    raise ValueError(f"vertical strategy {name!r} is not one of "
                     f"{', '.join(map(repr, VERTICAL_STRATEGIES))}")
  ratio, phased = VERTICAL_STRATEGIES[name]
  return {"droop_ratio": droop_ratio if ratio is None else ratio, "vertical_phased": phased}


def validate_gait(gait: GaitParams) -> None:
  """Checks a concrete (host) gait against GAIT_PARAMETERS's ranges; raises ValueError naming
  the field and its range in the field's units."""
  for p in GAIT_PARAMETERS.values():
    values = np.asarray(getattr(gait, p.field), dtype=float)
    if not np.all(p.contains(values, p.scale)):
      unit = " rad" if p.scale != 1.0 else ""
      raise ValueError(f"gait.{p.field} = {values} is outside the allowed range "
                       f"{p.range_text(p.scale).removesuffix(' ' + p.unit)}{unit}")
  phase = np.asarray(gait.phase0, dtype=float)
  if not np.all(np.isfinite(phase)):
    raise ValueError(f"gait.phase0 = {phase} must be finite")
