"""Tests for the Go1-proportioned quadruped walker.

Checks that the module constants match the compiled MJCF, that masses, joint ranges and
actuator limits are Go1's, and that the walker drops unchanged into dm_control's own
locomotion arenas and tasks.
"""

import mujoco
import numpy as np
import pytest
from dm_control import composer, mjcf
from dm_control.composer.variation import distributions
from dm_control.locomotion.arenas import corridors as corridor_arenas
from dm_control.locomotion.arenas import floors
from dm_control.locomotion.tasks import corridors as corridor_tasks
from dm_control.locomotion.tasks import go_to_target

from tmt_dmc.walkers import quadruped
from tmt_dmc.walkers.quadruped import Quadruped

STAND_ACTION = np.tile(quadruped.STAND_JOINTS, len(quadruped.LEGS))
CONTROL_TIMESTEP = 0.025

# Go1 figures quoted in the XML header (radians, newton metres).
GO1_ABDUCTION_RANGE = (-0.863, 0.863)
GO1_KNEE_RANGE = (-2.818, -0.888)
# The XML documents the hip range as deliberately changed from Go1's -0.686..4.501 rad.
DOCUMENTED_HIP_RANGE = (-1.0, 2.6)
GO1_HIP_TORQUE = 23.7  # also the abduction torque limit
GO1_KNEE_TORQUE = 35.55


@pytest.fixture(scope="module")
def walker_physics():
  """The walker alone, compiled (no free joint): for geometry and mass checks."""
  walker = Quadruped()
  return walker, mjcf.Physics.from_mjcf_model(walker.mjcf_model)


def test_hip_offsets_match_model(walker_physics):
  walker, physics = walker_physics
  for leg, offset in quadruped.HIP_OFFSETS.items():
    hip = walker.mjcf_model.find("body", f"{leg}_hip")
    np.testing.assert_allclose(physics.bind(hip).pos, offset, atol=1e-9, err_msg=leg)
    assert hip.parent is walker.root_body


def test_leg_lengths_match_model(walker_physics):
  walker, physics = walker_physics
  for leg in quadruped.LEGS:
    thigh = physics.bind(walker.mjcf_model.find("body", f"{leg}_thigh"))
    calf = physics.bind(walker.mjcf_model.find("body", f"{leg}_calf"))
    foot = physics.bind(walker.mjcf_model.find("geom", f"{leg}_foot"))
    side = 1.0 if leg.endswith("left") else -1.0
    # The thigh sits ABDUCTION_OFFSET outboard of the abduction axis, in its own plane.
    np.testing.assert_allclose(thigh.pos, (0, side * quadruped.ABDUCTION_OFFSET, 0), atol=1e-9)
    np.testing.assert_allclose(calf.pos, (0, 0, -quadruped.THIGH_LENGTH), atol=1e-9)
    np.testing.assert_allclose(foot.pos, (0, 0, -quadruped.CALF_LENGTH), atol=1e-9)
    assert foot.size[0] == pytest.approx(quadruped.FOOT_RADIUS)
    assert physics.model.geom_type[foot.element_id] == mujoco.mjtGeom.mjGEOM_SPHERE


def test_total_mass_is_go1_like(walker_physics):
  _, physics = walker_physics
  total_mass = float(np.sum(physics.model.body_mass))
  assert 11.0 <= total_mass <= 13.5, total_mass


def test_joint_ranges_match_go1(walker_physics):
  walker, physics = walker_physics
  for leg in quadruped.LEGS:
    for joint_name, expected in (
      ("abduction", GO1_ABDUCTION_RANGE),
      ("hip", DOCUMENTED_HIP_RANGE),
      ("knee", GO1_KNEE_RANGE),
    ):
      joint = physics.bind(walker.mjcf_model.find("joint", f"{leg}_{joint_name}"))
      assert bool(physics.model.jnt_limited[joint.element_id])
      np.testing.assert_allclose(joint.range, expected, err_msg=f"{leg}_{joint_name}")


def test_actuator_limits_match_go1(walker_physics):
  walker, physics = walker_physics
  assert len(walker.actuators) == 12
  for actuator in walker.actuators:
    bound = physics.bind(actuator)
    limit = GO1_KNEE_TORQUE if actuator.name.endswith("knee") else GO1_HIP_TORQUE
    np.testing.assert_allclose(bound.forcerange, (-limit, limit), err_msg=actuator.name)
    # Position targets span exactly the joint's range.
    np.testing.assert_allclose(bound.ctrlrange, physics.bind(actuator.joint).range)


def _floor_env():
  walker = Quadruped()
  arena = floors.Floor()
  task = go_to_target.GoToTarget(
    walker=walker, arena=arena, physics_timestep=0.005, control_timestep=CONTROL_TIMESTEP
  )
  return walker, composer.Environment(task, random_state=0, strip_singleton_obs_buffer_dim=True)


def _gaps_corridor_env():
  walker = Quadruped()
  arena = corridor_arenas.GapsCorridor(
    platform_length=distributions.Uniform(0.3, 2.5),
    gap_length=distributions.Uniform(0.5, 1.25),
    corridor_width=10,
    corridor_length=100,
  )
  task = corridor_tasks.RunThroughCorridor(
    walker=walker,
    arena=arena,
    # The start platform begins at x = 0: spawn clear of its edge, as dm_control's
    # own examples do, so the hind feet are on the platform.
    walker_spawn_position=(0.5, 0, 0),
    physics_timestep=0.005,
    control_timestep=CONTROL_TIMESTEP,
  )
  # RunThroughCorridor enables the egocentric camera; rendering needs OpenGL, which a
  # headless test machine may lack, so turn it off before the environment is built.
  walker.observables.egocentric_camera.enabled = False
  return walker, composer.Environment(task, random_state=0, strip_singleton_obs_buffer_dim=True)


@pytest.mark.parametrize("make_env", [_floor_env, _gaps_corridor_env], ids=["floor", "gaps"])
def test_walker_drops_into_dm_control_tasks(make_env):
  walker, env = make_env()
  timestep = env.reset()
  physics = env.physics

  assert walker.root_body is walker.mjcf_model.find("body", "torso")
  assert len(walker.observable_joints) == 12
  assert [j.name for j in walker.observable_joints] == list(quadruped.JOINT_NAMES)
  assert len(walker.end_effectors) == 4
  assert len(walker.ground_contact_geoms) == 4
  assert walker.egocentric_camera is not None
  assert physics.bind(walker.egocentric_camera).element_id >= 0

  for key in ("walker/joints_pos", "walker/joints_vel", "walker/sensors_touch"):
    assert key in timestep.observation
  assert "walker/egocentric_camera" not in timestep.observation

  for _ in range(50):
    timestep = env.step(STAND_ACTION)
    assert -1.0 <= walker.aliveness(physics) <= 0.0
    for key, value in timestep.observation.items():
      assert np.all(np.isfinite(value)), key
    assert not timestep.last(), "the standing walker's episode ended early"
  assert np.isfinite(timestep.reward)


def test_walker_stands_on_floor_for_two_seconds():
  walker, env = _floor_env()
  env.reset()
  physics = env.physics
  for _ in range(round(2.0 / CONTROL_TIMESTEP)):
    timestep = env.step(STAND_ACTION)
    assert not timestep.last()
  assert walker.aliveness(physics) > -0.02
  assert physics.bind(walker.root_body).xpos[2] > 0.2
  assert not walker.has_fallen(physics)
