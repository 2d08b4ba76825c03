"""The robot and its scene, built in code with `mujoco.MjSpec`.

One compiled `mujoco.MjModel` feeds both MJX and CPU MuJoCo.

Frames. Module i (0 = head) is a body whose local x axis points toward the
head; its origin is the module centre. Joint k (1..n_joints) joins module k-1
to module k at the hinge point half a pitch behind module k-1's centre. Yaw
joints turn about local z, pitch joints about local y. For each joint the
"left" direction is `axis x x_hat` (+y for yaw, -z for pitch): the cable on
that side lengthens as the joint angle grows, as model §3's Lgeo_left does.

Cables. A cable's free span is a spatial tendon through two sites: one on the parent at
axial offset +L2 from the hinge, one on the child at -L2, both at lateral offset L1 on
their side, so its length is the straight-line distance of model §3 by construction
(tests/test_model.py checks it). The line is inextensible (model §1) and wound on a spool:
each cable has a spool of its own, a body with one slide joint whose coordinate is the
length of line let out (`spool_name`), and the tendon runs on past a pulley into a
second branch whose length is SPOOL_LINE_M less that coordinate. The tendon's upper
length limit, SPOOL_LINE_M, is the line: the span can never be longer than the line let
out, and it pulls only (a one-sided MuJoCo constraint that the solver holds as stiffly as
MuJoCo resolves at the step: `physics.line_impedance`). The spool is driven by the servo (model §1): a
position loop on the spool joint (the actuator, stiffness `cable_stiffness`, its force
clamped at the stall tension `max_tension`), the motor's back-EMF as the joint's damping
(`physics.back_emf_damping`: the motor's speed-torque line ends at the no-load speed),
and the rotor's inertia seen at the line as the joint's armature (`spool_inertia`). The
spools stand apart from the robot, below the ground, each a tree of its own: nothing but
the line connects them to it. docs/model_values.md ("Cable model") says why this and not a
stiff spring.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import mujoco
import numpy as np

from mjx_sidewind import physics
from mjx_sidewind.params import HORIZONTAL, VERTICAL, RobotParams, SimConfig
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.terrain import TerrainLayout

__all__ = ["SIDES", "N_MARKERS_DEFAULT", "SPOOL_LINE_M",
           "module_name", "joint_name", "cable_name", "spool_name", "post_name", "line_solref",
           "set_lines",
           "cable_tensions",
           "joint_axis", "left_direction", "SELF_CONTACT_MARGIN_DEG", "self_contact_limits",
           "capsule_clearance", "capsules_can_touch", "self_contact_pairs",
           "self_contact_bend_bound", "build_spec", "SensorLayout", "sensor_layout", "build_model",
           "model_index"]

SIDES = ("left", "right")
N_MARKERS_DEFAULT = 13  # model §5.1: centre of geometry from 13 markers
_X_TO_Z_QUAT = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # capsule z -> x
_INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                "euler": mujoco.mjtIntegrator.mjINT_EULER}
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


def module_name(i: int) -> str:
  return f"module_{i}"


def joint_name(k: int) -> str:
  return f"joint_{k}"


def cable_name(k: int, side: str) -> str:
  return f"cable_{k}_{side}"


def spool_name(k: int, side: str) -> str:
  """The spool body and its slide joint of cable (k, side)."""
  return f"spool_{k}_{side}"


def post_name(p: int) -> str:
  return f"post_{p}"


# Line on the spool's side of the pulley when none is let out, m: the spool joint's
# coordinate (line let out) stays far below it (commanded lengths stay under 0.4 m).
SPOOL_LINE_M = 1.0
_SPOOL_DEPTH_M = 2.0  # spools hang this far below the ground, out of every view


def line_solref(dt: float) -> list[float]:
  """The line's constraint time constant and damping ratio (MuJoCo solref): 2 dt, the
  stiffest the step resolves (MuJoCo itself raises a smaller time constant to 2 dt), and
  critical damping."""
  return [2.0 * dt, 1.0]


def joint_axis(plane: str) -> np.ndarray:
  """Hinge axis in the child's frame for a joint of `plane`."""
  return np.array([0.0, 0.0, 1.0]) if plane == HORIZONTAL else np.array([0.0, 1.0, 0.0])


def left_direction(plane: str) -> np.ndarray:
  """Unit vector toward the "left" cable: axis x x_hat."""
  return np.cross(joint_axis(plane), [1.0, 0.0, 0.0])


def _friction5(mu: float) -> list[float]:
  # Sliding, torsional, rolling. Torsional and rolling are unused at condim 3.
  return [mu, mu, 0.005, 1e-4, 1e-4]


# Bend past a joint's limit that the self-contact culling allows for, deg: the stops are
# soft (solref), so a loaded joint passes its limit. Assumption: CPU MuJoCo measured joints
# at most 23 deg past the calibrated 50.4 deg limit (73.5 deg) and 1.5 deg past a 90 deg
# one, reference gait and a 90 deg coil, G 0-1, flat and posts. The pairs left out stay
# apart up to 108.5 deg; an episode bending past the bound is reported unstable
# (`self_contact_bend_bound`), as a soft stop (stop_timeconst 0.2 s) lets a joint fold.
SELF_CONTACT_MARGIN_DEG = 10.0


def self_contact_limits(robot: RobotParams) -> np.ndarray:
  """Bend bound of joints 1..n_joints the self-contact culling assumes, rad: the largest
  limit an episode may be given (`physics.PARAMETERS`) plus SELF_CONTACT_MARGIN_DEG."""
  high = {HORIZONTAL: physics.PARAMETERS["yaw_limit_deg"].high,
          VERTICAL: physics.PARAMETERS["pitch_limit_deg"].high}
  return np.radians([high[p] + SELF_CONTACT_MARGIN_DEG for p in robot.joint_planes])


def _segment_distance(p1, d1, p2, d2) -> np.ndarray:
  """Distance between segments p1 + s d1 and p2 + t d2, s, t in [-1, 1] (batched (N, 3))."""
  w = p1 - p2
  a, b, c = (d1 * d1).sum(-1), (d1 * d2).sum(-1), (d2 * d2).sum(-1)
  e, f = (d1 * w).sum(-1), (d2 * w).sum(-1)
  den = a * c - b * b
  safe = np.where(den > 1e-12 * a * c, den, 1.0)
  s = np.where(den > 1e-12 * a * c, (b * f - c * e) / safe, 0.0)
  t = np.where(den > 1e-12 * a * c, (a * f - b * e) / safe, 0.0)
  # The minimum is the interior one or lies on an edge (one parameter at +-1).
  candidates = [(np.clip(s, -1, 1), np.clip(t, -1, 1))]
  for end in (-1.0, 1.0):
    candidates.append((np.full_like(s, end), np.clip((f + b * end) / c, -1, 1)))
    candidates.append((np.clip((b * end - e) / a, -1, 1), np.full_like(s, end)))
  return np.min([np.linalg.norm(w + s_[:, None] * d1 - t_[:, None] * d2, axis=-1)
                 for s_, t_ in candidates], axis=0)


def capsule_clearance(robot: RobotParams, planes: tuple[str, ...], q: np.ndarray) -> np.ndarray:
  """Surface distance, m (< 0: overlap), between the capsules of modules i and i + k for the
  angles q (N, k), rad, of the k joints between them, bending in `planes`."""
  n = q.shape[0]
  rot, pos = np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3))
  half = np.array([robot.pitch / 2, 0.0, 0.0])
  for m, plane in enumerate(planes):
    anchor = pos - rot @ half  # the hinge, half a pitch behind the parent's centre
    c, s, zero, one = np.cos(q[:, m]), np.sin(q[:, m]), np.zeros(n), np.ones(n)
    if plane == HORIZONTAL:
      r = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    else:
      r = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    rot = rot @ np.moveaxis(np.array(r), (0, 1), (-2, -1))
    pos = anchor - rot @ half
  h = robot.capsule_half_length
  return (_segment_distance(np.zeros((n, 3)), np.broadcast_to([h, 0.0, 0.0], (n, 3)), pos,
                            h * rot[:, :, 0]) - 2 * robot.module_radius)


@functools.lru_cache(maxsize=None)
def capsules_can_touch(robot: RobotParams, planes: tuple[str, ...],
                       limits: tuple[float, ...], max_boxes: int = 1 << 18) -> bool:
  """Whether modules k = len(planes) apart can touch with each joint between them within
  +-limits (rad). False is proved: branch and bound over the box of joint angles, where a
  box's clearance is at least its centre's less sum_m half_width_m rho_m, rho_m the chain
  length from joint m to the far end of the last capsule's axis (no point moves further per
  radian of that joint). True: a sampled or bisected configuration touches, or the bound
  needs more than `max_boxes` boxes (the pair is kept)."""
  k, lim = len(planes), np.asarray(limits)
  rho = (k - np.arange(k) - 0.5) * robot.pitch + robot.capsule_half_length
  q = np.random.default_rng(0).uniform(-lim, lim, (4096, k))
  if np.any(capsule_clearance(robot, planes, q) <= 0):
    return True
  lo, hi = -lim[None], lim[None]
  while len(lo):
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    clearance = capsule_clearance(robot, planes, centre)
    if np.any(clearance <= 0):
      return True
    open_ = clearance - half @ rho <= 0
    lo, hi, half = lo[open_], hi[open_], half[open_]
    if len(lo) > max_boxes:
      return True
    rows, axis = np.arange(len(lo)), np.argmax(half * rho, axis=1)
    mid = (lo[rows, axis] + hi[rows, axis]) / 2
    lower_hi, upper_lo = hi.copy(), lo.copy()
    lower_hi[rows, axis], upper_lo[rows, axis] = mid, mid
    lo, hi = np.concatenate([lo, upper_lo]), np.concatenate([lower_hi, hi])
  return False


def _self_contact_candidates(robot: RobotParams) -> list[tuple[int, int]]:
  """Module pairs (i, j), j >= i + self_contact_min_separation (none without self-contact)."""
  if not robot.self_contact:
    return []
  return [(i, j) for i in range(robot.n_modules)
          for j in range(i + robot.self_contact_min_separation, robot.n_modules)]


def self_contact_pairs(robot: RobotParams) -> list[tuple[int, int]]:
  """The module pairs (i, j) that get a self-contact pair: the candidates, less (with
  `self_contact_culling`) those that cannot touch within `self_contact_limits`."""
  limits = self_contact_limits(robot)
  return [(i, j) for i, j in _self_contact_candidates(robot)
          if not robot.self_contact_culling
          or capsules_can_touch(robot, robot.joint_planes[i:j], tuple(limits[i:j]))]


def self_contact_bend_bound(robot: RobotParams) -> np.ndarray:
  """Bend of joints 1..n_joints, rad, past which a left-out self-contact pair might touch:
  `self_contact_limits` where `self_contact_pairs` leaves any out, else inf."""
  culled = len(self_contact_pairs(robot)) < len(_self_contact_candidates(robot))
  return self_contact_limits(robot) if culled else np.full(robot.n_joints, np.inf)


def build_spec(robot: RobotParams, sim: SimConfig, n_posts: int = 0,
               physical: PhysicalParams | None = None,
               hfield: TerrainLayout | None = None) -> mujoco.MjSpec:
  """Returns the MjSpec of the robot on a ground plane with `n_posts` mocap posts, with
  the host values `physical` (default: the default profile); with `hfield`, the ground
  is a height field of that layout (level until an episode writes its heights)."""
  phys = physics.profile() if physical is None else physical
  spec = mujoco.MjSpec()
  spec.modelname = "mjx_sidewind"
  spec.option.timestep = sim.dt
  spec.option.integrator = _INTEGRATORS[sim.integrator]
  spec.option.solver = _SOLVERS[sim.solver]
  spec.option.iterations = sim.iterations
  spec.option.ls_iterations = sim.ls_iterations
  spec.option.cone = _CONES[sim.cone]
  spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
  spec.compiler.degree = False

  radius = robot.module_radius
  half_cyl = robot.capsule_half_length
  solref = [float(phys.contact_timeconst), float(phys.contact_dampratio)]
  world = spec.worldbody

  if hfield is None:
    world.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                   contype=0, conaffinity=0, rgba=[0.55, 0.55, 0.5, 1])
  else:
    _add_height_field(spec, hfield)

  modules, parent = [], world
  for i in range(robot.n_modules):
    pos = [0.0, 0.0, radius] if i == 0 else [-robot.pitch, 0.0, 0.0]
    body = parent.add_body(name=module_name(i), pos=pos)
    if i == 0:
      body.add_freejoint(name="root")
    else:
      plane = robot.joint_planes[i - 1]
      limit = math.radians(phys.yaw_limit_deg if plane == HORIZONTAL else phys.pitch_limit_deg)
      body.add_joint(name=joint_name(i), type=mujoco.mjtJoint.mjJNT_HINGE,
                     pos=[robot.pitch / 2, 0, 0], axis=joint_axis(plane).tolist(),
                     limited=mujoco.mjtLimited.mjLIMITED_TRUE, range=[-limit, limit],
                     solref_limit=[float(phys.stop_timeconst), float(phys.stop_dampratio)],
                     frictionloss=float(phys.joint_friction), damping=float(phys.joint_damping),
                     stiffness=float(phys.joint_stiffness))
    body.add_geom(name=module_name(i), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  size=[radius, half_cyl, 0], quat=list(_X_TO_Z_QUAT),
                  mass=float(phys.module_mass),
                  contype=0, conaffinity=0, rgba=[0.2, 0.45, 0.8, 1])
    modules.append(body)
    parent = body

  # Markers: head tip, each hinge, tail tip (evenly spaced at the pitch).
  modules[0].add_site(name="marker_0", pos=[robot.pitch / 2, 0, 0], size=[0.005, 0, 0])
  for k in range(1, robot.n_modules):
    modules[k].add_site(name=f"marker_{k}", pos=[robot.pitch / 2, 0, 0], size=[0.005, 0, 0])
  modules[-1].add_site(name=f"marker_{robot.n_modules}", pos=[-robot.pitch / 2, 0, 0],
                       size=[0.005, 0, 0])

  L1, L2 = float(phys.cable_lateral_offset), float(phys.cable_axial_offset)
  for k in range(1, robot.n_modules):
    side_dir = left_direction(robot.joint_planes[k - 1])
    for s_i, (side, sign) in enumerate(zip(SIDES, (1.0, -1.0))):
      name = cable_name(k, side)
      offset = sign * L1 * side_dir
      p_site = modules[k - 1].add_site(name=f"{name}_parent",
                                       pos=(np.array([-robot.pitch / 2 + L2, 0, 0]) + offset).tolist(),
                                       size=[0.003, 0, 0])
      c_site = modules[k].add_site(name=f"{name}_child",
                                   pos=(np.array([robot.pitch / 2 - L2, 0, 0]) + offset).tolist(),
                                   size=[0.003, 0, 0])
      # The spool: line let out is its coordinate q, and the second branch runs from a
      # fixed site to the spool's, SPOOL_LINE_M - q long (the joint's axis points back; at
      # qpos0, q = 0, every line is let out by nothing: episodes start from their own qpos).
      anchor = np.array([0.2 * k, 0.2 * s_i, -_SPOOL_DEPTH_M])
      spool_site = world.add_site(name=f"{name}_spool_anchor", pos=anchor.tolist(),
                                  size=[0.003, 0, 0], group=5)
      spool = world.add_body(name=spool_name(k, side),
                             pos=(anchor + [SPOOL_LINE_M, 0, 0]).tolist())
      # Its body's mass on a geom that touches nothing (MJCF keeps a geom's mass; MuJoCo's
      # writer drops an explicit inertial of a body without geoms).
      spool.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0],
                     mass=physics.SPOOL_BODY_MASS_KG, contype=0, conaffinity=0, group=5)
      spool.add_joint(name=spool_name(k, side), type=mujoco.mjtJoint.mjJNT_SLIDE,
                      axis=[-1.0, 0.0, 0.0], armature=float(phys.spool_inertia),
                      damping=float(physics.back_emf_damping(phys)))
      end_site = spool.add_site(name=f"{name}_spool", pos=[0, 0, 0], size=[0.003, 0, 0], group=5)
      tendon = spec.add_tendon(name=name, width=0.001, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                               range=[0.0, SPOOL_LINE_M], solref_limit=line_solref(sim.dt))
      tendon.wrap_site(p_site.name)
      tendon.wrap_site(c_site.name)
      tendon.wrap_pulley(1.0)
      tendon.wrap_site(spool_site.name)
      tendon.wrap_site(end_site.name)
      act = spec.add_actuator(name=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              target=spool_name(k, side))
      act.set_to_position(kp=float(phys.cable_stiffness))
      act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
      act.forcerange = [-float(phys.max_tension), float(phys.max_tension)]
      act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

  for p in range(n_posts):
    # Mocap posts: their positions are per-environment state (Data.mocap_pos).
    body = world.add_body(name=post_name(p), mocap=True, pos=[10.0 + p, 10.0, robot.post_height / 2])
    body.add_geom(name=post_name(p), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  size=[robot.post_diameter / 2, robot.post_height / 2, 0],
                  contype=0, conaffinity=0, rgba=[0.9, 0.9, 0.85, 1])

  # Explicit contact pairs: MJX pays for every candidate pair, every step.
  def add_pair(g1: str, g2: str, mu: float):
    spec.add_pair(geomname1=g1, geomname2=g2, condim=3, friction=_friction5(mu), solref=solref)

  for i in range(robot.n_modules):
    add_pair("ground", module_name(i), float(phys.ground_friction))
  for p in range(n_posts):
    for i in range(robot.n_modules):
      add_pair(post_name(p), module_name(i), float(phys.post_friction))
  for i, j in self_contact_pairs(robot):
    add_pair(module_name(i), module_name(j), float(phys.ground_friction))

  for m in range(robot.n_modules + 1):
    spec.add_sensor(name=f"marker_{m}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"marker_{m}")
  for k in range(1, robot.n_modules):
    spec.add_sensor(name=joint_name(k), type=mujoco.mjtSensor.mjSENS_JOINTPOS,
                    objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=joint_name(k))
  set_lines(spec, robot, sim, phys)
  for kind, suffix in ((mujoco.mjtSensor.mjSENS_ACTUATORFRC, "force"),
                       (mujoco.mjtSensor.mjSENS_JOINTPOS, "spool"),
                       (mujoco.mjtSensor.mjSENS_JOINTVEL, "spool_speed")):
    objtype = (mujoco.mjtObj.mjOBJ_ACTUATOR if kind == mujoco.mjtSensor.mjSENS_ACTUATORFRC
               else mujoco.mjtObj.mjOBJ_JOINT)
    for k in range(1, robot.n_modules):
      for side in SIDES:
        target = cable_name(k, side) if objtype == mujoco.mjtObj.mjOBJ_ACTUATOR else spool_name(k, side)
        spec.add_sensor(name=f"{cable_name(k, side)}_{suffix}", type=kind, objtype=objtype,
                        objname=target)
  return spec


def set_lines(spec: mujoco.MjSpec, robot: RobotParams, sim: SimConfig,
               phys: PhysicalParams) -> None:
  """Sets each line's impedance and its servo's gain (`physics.line_impedance`,
  `servo_gain`) from the lines' mobility at qpos0 in `spec` as it stands (`build_spec`
  calls it; call it again after changing what the lines move, e.g. fixing the head)."""
  invweight = spec.compile().tendon_invweight0
  compliance = physics.line_compliance(invweight, sim.dt)
  impedance = physics.line_impedance(invweight, sim.dt)
  gain = physics.servo_gain(float(phys.cable_stiffness), compliance)
  for i, (k, side) in enumerate((k, side) for k in range(1, robot.n_modules) for side in SIDES):
    spec.tendon(cable_name(k, side)).solimp_limit = physics.line_solimp(impedance[i]).tolist()
    spec.actuator(cable_name(k, side)).set_to_position(kp=float(gain[i]))


@dataclasses.dataclass(frozen=True)
class SensorLayout:
  """Slices of `sensordata` for each observable."""

  markers: slice  # (n_markers*3,) world positions, m
  joint_angles: slice  # (n_joints,) rad
  cable_forces: slice  # (2*n_joints,) the servo loop's force on each spool, N (<= 0: reeling in)
  spool_lengths: slice  # (2*n_joints,) line let out, m
  spool_speeds: slice  # (2*n_joints,) rate of line let out, m/s


def sensor_layout(robot: RobotParams) -> SensorLayout:
  n_mark, n_j = robot.n_modules + 1, robot.n_joints
  first = 3 * n_mark + n_j
  return SensorLayout(markers=slice(0, 3 * n_mark),
                      joint_angles=slice(3 * n_mark, first),
                      cable_forces=slice(first, first + 2 * n_j),
                      spool_lengths=slice(first + 2 * n_j, first + 4 * n_j),
                      spool_speeds=slice(first + 4 * n_j, first + 6 * n_j))


def cable_tensions(sensordata, speed_after, layout: SensorLayout, inertia, damping, dt: float):
  """Tension of each line over a step, N (>= 0 to the solver's tolerance), numpy or jax with
  any leading axes: the spool's equation of motion as implicitfast integrates it,
  (inertia + dt damping) (v' - v) / dt = T + drive - damping v, solved for T. `sensordata`
  is the step's (MuJoCo's sensors read the state before the step: the drive and the speed
  v), `speed_after` the spools' speeds after it (v', qvel); `inertia` (kg: the spool's
  armature and body) and `damping` (`physics.back_emf_damping`, N s/m) are the episode's,
  broadcast against the leading axes with a trailing one."""
  speed = sensordata[..., layout.spool_speeds]
  drive = sensordata[..., layout.cable_forces]
  return (inertia + dt * damping) * (speed_after - speed) / dt - drive + damping * speed


def _add_height_field(spec: mujoco.MjSpec, layout: TerrainLayout) -> None:
  """The ground as a height field named "ground" (so its contact pairs are the ground's):
  heights in [-max_elevation, max_elevation] about z = 0 (`terrain.hfield_data`)."""
  n, e = layout.hfield_cells, layout.max_elevation
  spec.add_hfield(name="ground", nrow=n, ncol=n, userdata=[0.5] * (n * n),
                  size=[layout.hfield_half_size, layout.hfield_half_size, 2 * e,
                        layout.hfield_base])
  spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="ground",
                          pos=[0.0, layout.hfield_centre_y, -e], contype=0, conaffinity=0,
                          rgba=[0.55, 0.55, 0.5, 1])


def build_model(robot: RobotParams = RobotParams(), sim: SimConfig = SimConfig(),
                n_posts: int = 0, physical: PhysicalParams | None = None,
                hfield: TerrainLayout | None = None) -> mujoco.MjModel:
  """Compiles the robot and scene into an MjModel (physical values, height field: see
  build_spec)."""
  return build_spec(robot, sim, n_posts, physical, hfield).compile()


def model_index(m: mujoco.MjModel, robot: RobotParams, base: PhysicalParams) -> physics.ModelIndex:
  """The index (`physics.ModelIndex`) of the fields that carry the physical values, of a
  model compiled by `build_model` from `base`."""
  names = lambda objtype, n: [mujoco.mj_id2name(m, objtype, i) or "" for i in range(n)]  # noqa: E731
  geom = names(mujoco.mjtObj.mjOBJ_GEOM, m.ngeom)
  pair_g1 = [geom[g] for g in m.pair_geom1]
  pair_g2 = [geom[g] for g in m.pair_geom2]
  ground = np.array([a == "ground" or b == "ground" for a, b in zip(pair_g1, pair_g2)])
  post = np.array([a.startswith("post_") or b.startswith("post_") for a, b in
                   zip(pair_g1, pair_g2)])
  hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
  planes = ["" if not h else robot.joint_planes[j - 1] for j, h in enumerate(hinge)]
  yaw = np.array([p == HORIZONTAL for p in planes])
  hinge_dof = np.zeros(m.nv, bool)
  hinge_dof[m.jnt_dofadr[hinge]] = True
  spool_dof = np.zeros(m.nv, bool)
  for k in range(1, robot.n_modules):
    for side in SIDES:
      spool_dof[m.jnt_dofadr[m.joint(spool_name(k, side)).id]] = True
  module_body = np.zeros(m.nbody, bool)
  for i in range(robot.n_modules):
    module_body[m.body(module_name(i)).id] = True
  site_centre = m.site_pos.copy()
  axial, lateral = np.zeros_like(site_centre), np.zeros_like(site_centre)
  cable_site = np.zeros(m.nsite, bool)
  l1, l2 = float(base.cable_lateral_offset), float(base.cable_axial_offset)
  for k in range(1, robot.n_modules):
    side_dir = left_direction(robot.joint_planes[k - 1])
    for side, sign in zip(SIDES, (1.0, -1.0)):
      for end, ax in (("parent", 1.0), ("child", -1.0)):
        s = m.site(f"{cable_name(k, side)}_{end}").id
        cable_site[s] = True
        axial[s] = [ax, 0.0, 0.0]
        lateral[s] = sign * side_dir
        site_centre[s] = m.site_pos[s] - l2 * axial[s] - l1 * lateral[s]
  return physics.ModelIndex(base={f: np.array(getattr(m, f)) for f in physics.FIELDS},
                    base_mass=float(base.module_mass), base_l1=l1,
                    base_spool_inertia=float(base.spool_inertia), dt=float(m.opt.timestep),
                    ground_pair=ground,
                    post_pair=post, hinge_jnt=hinge, yaw_jnt=yaw, hinge_dof=hinge_dof,
                    spool_dof=spool_dof, module_body=module_body,
                    site_centre=site_centre, site_axial=axial, site_lateral=lateral,
                    cable_site=cable_site)
