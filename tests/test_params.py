"""Parameter defaults keep their sources; bad input is rejected with the field and its range."""

import dataclasses
import math

import pytest

import mjx_sidewind as ms
from mjx_sidewind.params import validate_gait


def test_servo_derived_limits():
  robot = ms.RobotParams()
  assert robot.max_tension == pytest.approx(1.4 / 0.00475, rel=1e-9)  # ~295 N, SPEC §1
  assert robot.max_reel_speed == pytest.approx(0.02835, rel=1e-3)  # ~28 mm/s, SPEC §1
  assert robot.pitch == pytest.approx(1.31 / 12)


def test_cable_geometry_satisfies_spec_constraints():
  robot = ms.RobotParams()
  L1, L2 = robot.cable_lateral_offset, robot.cable_axial_offset
  phi = math.degrees(math.atan2(L1, L2))
  assert 41.25 < phi < 48.75  # SPEC §3: both cables usable up to 82.5 deg
  assert math.hypot(L1, L2) <= robot.loosening_rate + 1e-12  # loosened cable stays slack
  assert L1 < robot.module_radius  # anchors fit inside the module
  assert robot.joint_range_deg >= 82.5  # SPEC §5.3 commands up to 82.5 deg


def test_mass_from_parts():
  robot = ms.RobotParams()
  assert robot.module_mass == pytest.approx(0.0982 + robot.case_mass + 0.02)
  assert 1.5 < robot.total_mass < 3.0


def test_reference_frequency_is_trackable():
  robot = ms.RobotParams()
  gait = ms.reference_gait(robot)
  peak_rate = robot.loosening_rate * 2 * math.pi * gait.amp_h * gait.omega
  assert peak_rate == pytest.approx(0.8 * robot.max_reel_speed, rel=1e-6)


@pytest.mark.parametrize("field, value, message", [
    ("G", -0.1, "gait.G"),
    ("G", 3.5, "gait.G"),
    ("amp_h", math.radians(85), "gait.amp_h"),
    ("amp_v", -0.1, "gait.amp_v"),
    ("xi_h", 0.0, "gait.xi_h"),
    ("xi_v", -1.0, "gait.xi_v"),
    ("omega", 0.0, "gait.omega"),
    ("omega", float("nan"), "gait.omega"),
])
def test_bad_gait_names_field_and_range(field, value, message):
  gait = ms.reference_gait()._replace(**{field: value})
  with pytest.raises(ValueError, match=message + r".*allowed range"):
    validate_gait(gait, ms.RobotParams())


@pytest.mark.parametrize("kwargs, message", [
    ({"dt": 0.0}, "dt"),
    ({"dt": -1e-3}, "dt"),
    ({"solver": "pgs"}, "solver"),
    ({"iterations": 0}, "iterations"),
    ({"phase_reference": "tail"}, "phase_reference"),
])
def test_bad_sim_config(kwargs, message):
  with pytest.raises(ValueError, match=message):
    ms.SimConfig(**kwargs)


def test_bad_robot_params():
  with pytest.raises(ValueError, match="ground_friction"):
    ms.RobotParams(ground_friction=-1)
  with pytest.raises(ValueError, match="n_modules"):
    ms.RobotParams(n_modules=2)
  with pytest.raises(dataclasses.FrozenInstanceError):
    ms.RobotParams().n_modules = 5  # type: ignore[misc]


def test_unknown_terrain_and_too_large_step():
  with pytest.raises(ValueError, match="terrain"):
    ms.Simulator(terrain="sand")
  with pytest.raises(ValueError, match="contact_timeconst"):
    ms.Simulator(sim=ms.SimConfig(dt=0.015))
