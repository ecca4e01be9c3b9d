"""The humanoid biped: its walker, its character and limb geometry, and its motions.

Modelled on tests/test_walker.py and dm_control's own walker tests (observables,
actions, the walker in `Floor` and in a corridor task), then the leg IK, the reference
tables, and the biped in the batched engine.
"""

import os

import mujoco
import numpy as np
import pytest
import torch
from dm_control import composer, mjcf
from dm_control.composer.observation.observable import base as observable_base
from dm_control.locomotion.arenas import corridors as corridor_arenas
from dm_control.locomotion.arenas import floors
from dm_control.locomotion.tasks import corridors as corridor_tasks
from dm_control.locomotion.tasks import go_to_target
from tensordict import TensorDict

from tmt_dmc import characters, motions
from tmt_dmc.characters import biped_legs
from tmt_dmc.motions import biped_gait, clip
from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig, observations
from tmt_dmc.sim.env import reference_qpos_qvel
from tmt_dmc.sim.physics import ModelIndex, build_model
from tmt_dmc.walkers import biped

CONTROL_TIMESTEP = 0.025
NOMINAL_ACTION = np.array(biped.STAND_JOINTS)
MOTIONS = ("biped_walk", "biped_jog", "biped_run", "biped_stand")
needs_gl = pytest.mark.skipif(
  not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"),
  reason="rendering needs MUJOCO_GL=osmesa (Debian's libosmesa6) or a display",
)


@pytest.fixture(scope="module")
def walker_physics():
  """The walker alone, compiled (no free joint): for geometry and mass checks."""
  walker = biped.Biped()
  return walker, mjcf.Physics.from_mjcf_model(walker.mjcf_model)


@pytest.fixture(scope="module")
def floor_model():
  """The biped on a Floor, with its free joint: (physics, walker, index)."""
  character = characters.get("biped")
  physics, walker, _ = build_model(character=character)
  return physics, walker, ModelIndex.from_physics(physics, walker, character)


# ---- the walker ----------------------------------------------------------------------


def test_geometry_constants_match_the_model(walker_physics):
  walker, physics = walker_physics
  for side in biped.SIDES:
    thigh = walker.mjcf_model.find("body", f"{side}_thigh")
    assert thigh.parent is walker.root_body
    np.testing.assert_allclose(physics.bind(thigh).pos, biped.HIP_OFFSETS[side], atol=1e-12)
    shin = physics.bind(walker.mjcf_model.find("body", f"{side}_shin"))
    foot = physics.bind(walker.mjcf_model.find("body", f"{side}_foot"))
    np.testing.assert_allclose(shin.pos, (0, 0, -biped.THIGH_LENGTH), atol=1e-12)
    np.testing.assert_allclose(foot.pos, (0, 0, -biped.SHIN_LENGTH), atol=1e-12)
    sole = physics.bind(walker.mjcf_model.find("geom", f"{side}_foot"))
    assert physics.model.geom_type[sole.element_id] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(sole.pos, biped.FOOT_CENTRE, atol=1e-12)
    np.testing.assert_allclose(sole.size, biped.FOOT_HALF_SIZE, atol=1e-12)
    # The ankle stands ANKLE_HEIGHT above a flat sole.
    assert -biped.FOOT_CENTRE[2] + biped.FOOT_HALF_SIZE[2] == pytest.approx(biped.ANKLE_HEIGHT)


def test_masses_are_de_leva_fractions_of_65_kg(walker_physics):
  walker, physics = walker_physics
  total = float(np.sum(physics.model.body_mass))
  assert total == pytest.approx(biped.MASS, abs=0.1)

  def mass(body):
    return float(physics.bind(walker.mjcf_model.find("body", body)).mass)

  # de Leva (1996), males: thigh 14.16 %, shank 4.33 %, foot 1.37 %, head 6.94 %.
  for body, fraction in (
    ("left_thigh", 0.1416),
    ("right_shin", 0.0433),
    ("left_foot", 0.0137),
    ("head", 0.0694),
  ):
    assert mass(body) / total == pytest.approx(fraction, abs=0.002), body
  trunk = mass("torso") + mass("chest")
  assert trunk / total == pytest.approx(0.4346, abs=0.003)


def test_standing_figure_is_1_70_m_with_human_proportions(floor_model):
  physics, walker, index = floor_model
  physics.data.qpos[index.root_qpos] = (0, 0, biped.STAND_HEIGHT, 1, 0, 0, 0)
  physics.data.qpos[index.joint_qpos] = 0.0  # standing straight, arms down
  physics.data.qpos[index.root_qpos.start + 2] = biped.ANKLE_HEIGHT + 2 * biped.THIGH_LENGTH
  physics.forward()
  head = physics.bind(walker.mjcf_model.find("geom", "head"))
  crown = head.xpos[2] + head.size[0]
  assert crown == pytest.approx(biped.HEIGHT, abs=0.02)
  # Winter's fractions of the stature: thigh and shank 0.245 H, hip joint 0.53 H.
  assert biped.THIGH_LENGTH / biped.HEIGHT == pytest.approx(0.245, abs=0.005)
  assert biped.SHIN_LENGTH / biped.HEIGHT == pytest.approx(0.246, abs=0.005)
  hip_height = physics.bind(walker.root_body).xpos[2]
  assert hip_height / biped.HEIGHT == pytest.approx(0.53, abs=0.01)
  feet = physics.bind(walker.foot_geoms)
  np.testing.assert_allclose(feet.xpos[:, 2], biped.FOOT_HALF_SIZE[2], atol=1e-9)


def test_joints_actuators_and_human_torque_limits(walker_physics):
  walker, physics = walker_physics
  assert len(walker.actuators) == 21
  assert [a.name for a in walker.actuators] == list(biped.JOINT_NAMES)
  assert [j.name for j in walker.observable_joints] == list(biped.JOINT_NAMES)
  # dm_control's initializers write `upright_pose.qpos` in the MJCF's joint order.
  assert [j.name for j in walker.mocap_joints] == list(biped.JOINT_NAMES)
  for side in biped.SIDES:
    # 3-DoF hips, about z, x, y; the 2-DoF ankle about y then x.
    joints = [walker.mjcf_model.find("joint", f"{side}_{j}") for j in biped.LEG_JOINTS]
    axes = physics.bind(joints).axis
    np.testing.assert_array_equal(
      axes, [[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]]
    )
  for actuator in walker.actuators:
    bound = physics.bind(actuator)
    # Position targets span exactly the joint's range; torques in a human range.
    np.testing.assert_allclose(bound.ctrlrange, physics.bind(actuator.joint).range)
    low, high = bound.forcerange
    assert low == -high and 50.0 <= high <= 250.0, actuator.name
    assert physics.model.actuator_biastype[bound.element_id] == mujoco.mjtBias.mjBIAS_AFFINE
  knee = physics.bind(walker.mjcf_model.find("joint", "left_knee"))
  assert knee.range[0] == 0.0 and knee.range[1] > 2.0  # knees bend one way, like a human's


def test_action_spec_is_the_joint_ranges():
  walker = biped.Biped()
  spec = walker.action_spec
  assert spec.shape == (21,)
  physics = mjcf.Physics.from_mjcf_model(walker.mjcf_model)
  np.testing.assert_allclose(spec.minimum, physics.bind(walker.actuators).ctrlrange[:, 0])
  np.testing.assert_allclose(spec.maximum, physics.bind(walker.actuators).ctrlrange[:, 1])
  assert np.all(spec.minimum <= NOMINAL_ACTION) and np.all(NOMINAL_ACTION <= spec.maximum)


@pytest.mark.parametrize(
  "name",
  [
    "joints_pos",
    "joints_vel",
    "sensors_touch",
    "foot_contacts",
    "sensors_gyro",
    "sensors_accelerometer",
    "sensors_velocimeter",
    "sensors_framequat",
    "world_zaxis",
    "head_height",
    "end_effectors_pos",
    "prev_action",
  ],
)
def test_evaluate_observable(name):
  walker = biped.Biped()
  observable = getattr(walker.observables, name)
  physics = mjcf.Physics.from_mjcf_model(walker.mjcf_model)
  value = np.asarray(observable(physics))
  assert np.all(np.isfinite(value))


def test_observable_groups_and_named_elements():
  walker = biped.Biped(name="fred", marker_rgba=(1, 0, 1, 0.5))
  assert walker.mjcf_model.model == "fred"
  np.testing.assert_array_equal(walker.marker_geoms[0].rgba, (1, 0, 1, 0.5))
  for item in walker.observables.proprioception + walker.observables.kinematic_sensors:
    assert isinstance(item, observable_base.Observable)
  assert walker.root_body.name == "torso"
  assert walker.egocentric_camera.name == "egocentric"
  assert walker.side_camera.name == "side"
  assert [s.name for s in walker.foot_touch_sensors] == list(biped.FOOT_TOUCH_SENSORS)
  assert len(walker.fall_touch_sensors) == len(biped.FALL_BODIES) == 13
  assert len(walker.actuator_force_sensors) == 21
  assert [b.name for b in walker.end_effectors[:2]] == list(biped.FEET)
  # Contacts with the world only: no walker geom collides with another.
  physics = mjcf.Physics.from_mjcf_model(walker.mjcf_model)
  assert np.all(physics.model.geom_conaffinity == 0)
  assert set(physics.model.geom_contype) == {0, 1}  # 0: the face's ornaments


def _floor_env():
  walker = biped.Biped()
  task = go_to_target.GoToTarget(
    walker=walker,
    arena=floors.Floor(),
    physics_timestep=0.005,
    control_timestep=CONTROL_TIMESTEP,
  )
  return walker, composer.Environment(task, random_state=0, strip_singleton_obs_buffer_dim=True)


def _corridor_env():
  walker = biped.Biped()
  task = corridor_tasks.RunThroughCorridor(
    walker=walker,
    arena=corridor_arenas.EmptyCorridor(corridor_width=4, corridor_length=20),
    walker_spawn_position=(0.5, 0, 0),
    target_velocity=1.2,
    physics_timestep=0.005,
    control_timestep=CONTROL_TIMESTEP,
  )
  # RunThroughCorridor enables the egocentric camera: off unless rendering works here.
  walker.observables.egocentric_camera.enabled = bool(
    os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY")
  )
  return walker, composer.Environment(task, random_state=0, strip_singleton_obs_buffer_dim=True)


@pytest.mark.parametrize("make_env", [_floor_env, _corridor_env], ids=["floor", "corridor"])
def test_walker_stands_in_dm_control_tasks(make_env):
  walker, env = make_env()
  timestep = env.reset()
  physics = env.physics
  for key in ("walker/joints_pos", "walker/joints_vel", "walker/sensors_touch"):
    assert key in timestep.observation
  assert timestep.observation["walker/joints_pos"].shape == (21,)
  for _ in range(40):  # one second in the nominal pose
    timestep = env.step(NOMINAL_ACTION)
    for key, value in timestep.observation.items():
      assert np.all(np.isfinite(value)), key
    assert not timestep.last(), "the standing walker's episode ended early"
  assert np.isfinite(timestep.reward)
  assert walker.aliveness(physics) > -0.02
  assert physics.bind(walker.root_body).xpos[2] > 0.85
  assert not walker.has_fallen(physics)
  assert np.all(physics.bind(walker.foot_touch_sensors).sensordata > 0.0)
  # Zero action is a pose too (the joints' zero, clipped to their ranges): it steps.
  timestep = env.step(np.zeros(21))
  assert all(np.all(np.isfinite(v)) for v in timestep.observation.values())


@needs_gl
def test_walker_renders_headless():
  walker, env = _floor_env()
  env.reset()
  side = env.physics.render(48, 64, camera_id="walker/side")
  ego = env.physics.render(48, 64, camera_id="walker/egocentric")
  assert side.shape == (48, 64, 3) and np.std(side) > 5 and np.std(ego) > 1


# ---- the character and its legs ------------------------------------------------------


def test_the_biped_is_a_registered_character():
  character = characters.get("biped")
  assert character is characters.BIPED
  assert "biped" in characters.names() and characters.names()[0] == "quadruped"
  assert character.num_joints == 21 and character.feet == ("left_foot", "right_foot")
  assert character.mirror_feet == (("left_foot", "right_foot"),)
  assert character.foot_radius == biped.FOOT_HALF_SIZE[2]
  assert character.min_torso_height < min(
    motions.get(n).samples["root_height"].min() for n in MOTIONS
  )


def test_leg_kinematics_match_the_compiled_model(floor_model):
  physics, walker, index = floor_model
  limbs = characters.get("biped").limbs
  rng = np.random.default_rng(0)
  for _ in range(5):
    angles = np.array(biped.STAND_JOINTS) + rng.uniform(-0.4, 0.4, 21)
    physics.data.qpos[index.joint_qpos] = angles
    physics.data.qpos[index.root_qpos] = (0, 0, 1.2, 1, 0, 0, 0)
    physics.forward()
    feet = physics.bind(walker.foot_geoms)
    torso = physics.bind(walker.root_body).xpos
    np.testing.assert_allclose(limbs.forward_kinematics(angles) + torso, feet.xpos, atol=1e-9)
    np.testing.assert_allclose(limbs.foot_rotations(angles), feet.xmat.reshape(2, 3, 3), atol=1e-9)


def test_inverse_kinematics_round_trip():
  limbs = characters.get("biped").limbs
  rng = np.random.default_rng(1)
  angles = np.array(biped.STAND_JOINTS) + rng.uniform(-0.5, 0.5, (64, 21))
  angles[:, [3, 9]] = rng.uniform(0.1, 2.0, (64, 2))  # knees bent forwards
  feet, rotations = limbs.forward_kinematics(angles), limbs.foot_rotations(angles)
  solved = limbs.inverse_kinematics(feet, rotations, other_joints=angles)
  np.testing.assert_allclose(solved, angles, atol=1e-9)
  # With the feet kept parallel to the pelvis, FK(IK(x)) == x, non-leg joints nominal.
  # Feet within reach: raised 2 to 20 cm from the standing pose, moved up to 8 cm about.
  shift = rng.uniform(-0.08, 0.08, (32, 2, 3))
  shift[..., 2] = rng.uniform(0.02, 0.2, (32, 2))
  targets = limbs.forward_kinematics(np.array(biped.STAND_JOINTS)) + shift
  flat = limbs.inverse_kinematics(targets)
  np.testing.assert_allclose(limbs.forward_kinematics(flat), targets, atol=1e-9)
  np.testing.assert_allclose(
    limbs.foot_rotations(flat), np.broadcast_to(np.eye(3), (32, 2, 3, 3)), atol=1e-9
  )
  legs = np.r_[0:12]
  np.testing.assert_array_equal(
    np.delete(flat, legs, axis=-1)[0], np.delete(biped.STAND_JOINTS, legs)
  )


def test_inverse_kinematics_refuses_what_it_cannot_reach():
  limbs = characters.get("biped").limbs
  with pytest.raises(ValueError, match="left_foot: .* reaches 0.000 to 0.840 m"):
    limbs.inverse_kinematics(np.array([[0.0, 0.09, -1.2], [0.0, -0.09, -0.8]]))
  with pytest.raises(ValueError, match="shape"):
    limbs.inverse_kinematics(np.zeros((4, 3)))
  with pytest.raises(ValueError, match="six joints"):
    biped_legs.SixJointLegs(("a",), ((0, 0, 0),), 0.4, 0.4, (0, 0, 0), ((0, 5),), (0.0,) * 6)


# ---- the motions ---------------------------------------------------------------------


def test_biped_motions_are_registered_for_the_biped_alone():
  assert motions.names("biped") == MOTIONS
  assert not set(MOTIONS) & set(motions.names("quadruped"))
  for name in MOTIONS:
    motion = motions.get(name)
    assert motion.character == "biped"
    assert motion.samples["joint_angles"].shape[1:] == (21,)
    assert motion.samples["foot_positions"].shape[1:] == (2, 3)


@pytest.mark.parametrize(
  "name, low, high",
  [
    ("biped_walk", 0.8, 1.6),
    ("biped_jog", 2.0, 3.0),
    ("biped_run", 3.0, 4.5),
    ("biped_stand", 0, 0),
  ],
)
def test_speeds_are_in_the_documented_ranges(name, low, high):
  motion = motions.get(name)
  assert low <= motion.speed <= high
  assert motion.speed == pytest.approx(biped_gait.parameters(name).speed, abs=1e-6)


@pytest.mark.parametrize("name", MOTIONS)
def test_reference_angles_stay_in_the_joint_ranges(name, floor_model):
  _, _, index = floor_model
  angles = motions.get(name).samples["joint_angles"]
  assert np.all(angles >= index.ctrl_low - 1e-9) and np.all(angles <= index.ctrl_high + 1e-9)


def _sole_corners(centres, pitches):
  """Heights (..., 2 corners) of the sole's back and front bottom edges."""
  half_length, _, half_height = biped.FOOT_HALF_SIZE
  sin, cos = np.sin(pitches)[..., None], np.cos(pitches)[..., None]
  along = np.array([-half_length, half_length])
  return centres[..., 2:3] - along * sin - half_height * cos


@pytest.mark.parametrize("name", MOTIONS)
def test_stance_feet_are_on_the_ground_and_swing_feet_above_it(name):
  motion = motions.get(name)
  gait = biped_gait.BipedGait(biped_gait.parameters(name))
  phase = motion.samples["phase"]
  centres, pitches = gait.foot_poses_world(phase)
  lowest = _sole_corners(centres, pitches).min(axis=-1)
  stance = motion.samples["foot_contacts"]
  np.testing.assert_allclose(lowest[stance], 0.0, atol=1e-9)
  assert np.all(lowest[~stance] > -1e-9)
  # A flat stance foot's centre is the character's foot_radius (its half height) high.
  flat = stance & (np.abs(pitches) < 1e-9)
  assert flat.sum() >= 0.1 * stance.sum()
  heights = motion.samples["foot_positions"][..., 2]
  np.testing.assert_allclose(heights[flat], characters.get("biped").foot_radius, atol=1e-9)


@pytest.mark.parametrize("name", MOTIONS)
def test_reference_feet_are_the_legs_forward_kinematics(name):
  """The table's foot positions are where its joint angles put the feet, as the reward's
  end-effector term (which runs the character's FK) reads them."""
  from tmt_dmc.sim import rewards

  motion = motions.get(name)
  s = motion.samples
  root = np.concatenate([np.zeros((len(s["phase"]), 2)), s["root_height"][:, None]], -1)
  root_qpos = np.concatenate([root, s["root_orientation"]], -1)
  feet = rewards.foot_positions_in_heading_frame(root_qpos, s["joint_angles"], "biped")
  np.testing.assert_allclose(feet, s["foot_positions"], atol=1e-9)


@pytest.mark.parametrize("name", ["biped_walk", "biped_jog", "biped_run"])
def test_left_and_right_alternate_half_a_cycle_apart(name):
  motion = motions.get(name)
  contacts = motion.samples["foot_contacts"]
  half = len(contacts) // 2
  np.testing.assert_array_equal(contacts[:, 1], np.roll(contacts[:, 0], half))
  assert contacts[0, 0] and not contacts[-1, 0]  # the left foot lands at phase 0
  feet = motion.samples["foot_positions"]
  assert np.all(feet[:, 0, 1] > 0.0) and np.all(feet[:, 1, 1] < 0.0)  # left is left


def _support(name):
  contacts = motions.get(name).samples["foot_contacts"]
  return contacts.all(axis=-1).mean(), (~contacts.any(axis=-1)).mean()


def test_the_walk_has_double_support_and_no_flight():
  double, flight = _support("biped_walk")
  assert flight == 0.0 and 0.15 <= double <= 0.3
  assert _support("biped_stand") == (1.0, 0.0)


def test_jog_and_run_have_flights_the_run_the_longer():
  jog_double, jog_flight = _support("biped_jog")
  run_double, run_flight = _support("biped_run")
  assert jog_double == run_double == 0.0
  assert 0.1 <= jog_flight < run_flight <= 0.5


@pytest.mark.parametrize("name", ["biped_jog", "biped_run"])
def test_the_centre_of_mass_is_ballistic_in_the_flight(name, floor_model):
  physics, walker, index = floor_model
  motion = motions.get(name)
  phase = motion.samples["phase"]
  qpos, _ = reference_qpos_qvel(motion, phase, 0.0, index, physics.model.qpos0, physics.model.nv)
  pelvis = biped_gait.BipedGait(biped_gait.parameters(name)).pelvis_position(phase)
  qpos[:, index.root_qpos.start : index.root_qpos.start + 3] = pelvis
  com = np.empty((len(phase), 3))
  for k, row in enumerate(qpos):
    physics.data.qpos[:] = row
    mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)
    mujoco.mj_comPos(physics.model.ptr, physics.data.ptr)
    com[k] = physics.data.subtree_com[index.torso_body]
  dt = motion.period / len(phase)
  acceleration = (com[2:] - 2 * com[1:-1] + com[:-2]) / dt**2
  contacts = motion.samples["foot_contacts"][1:-1]
  air = (
    ~contacts.any(axis=-1) & ~np.roll(contacts, 1, 0).any(-1) & ~np.roll(contacts, -1, 0).any(-1)
  )
  assert air.sum() > 10
  np.testing.assert_allclose(acceleration[air, 0], 0.0, atol=1.0)
  np.testing.assert_allclose(acceleration[air, 2], -9.81, atol=1.0)


@pytest.mark.parametrize("name", ["biped_walk", "biped_jog", "biped_run"])
def test_arms_swing_against_the_legs_and_the_chest_against_the_pelvis(name):
  angles = motions.get(name).samples["joint_angles"]
  names = characters.get("biped").joint_names

  def joint(n):
    return angles[:, names.index(n)]

  # The left arm goes forward (negative pitch) as the left leg goes back (positive).
  for side in ("left", "right"):
    arm, leg = joint(f"{side}_shoulder_pitch"), joint(f"{side}_hip_pitch")
    assert np.corrcoef(arm, leg)[0, 1] < -0.5, side
  # The chest turns so that the forward arm's shoulder leads.
  assert np.corrcoef(joint("waist_yaw"), joint("right_shoulder_pitch"))[0, 1] < -0.9


def test_the_stand_is_the_nominal_pose_and_holds_still():
  motion = motions.get("biped_stand")
  character = characters.get("biped")
  # The breathing's mean height, a quarter cycle in, is the nominal pose exactly.
  np.testing.assert_allclose(motion.joint_angles(0.25), character.nominal_pose(), atol=1e-6)
  assert motion.root_height(0.25) == pytest.approx(character.standing_height, abs=1e-9)
  assert np.ptp(motion.samples["root_height"]) <= 0.0025
  assert np.abs(motion.samples["root_velocity"]).max() < 0.01
  assert np.abs(motion.samples["root_angular_velocity"]).max() == 0.0
  assert np.ptp(motion.samples["foot_positions"], axis=0).max() < 1e-9  # the feet stay put


@pytest.mark.parametrize("name", MOTIONS)
def test_shipped_clips_match_the_generator(name):
  path = clip.clip_path(name)
  assert os.path.getsize(path) <= 200 * 1024
  shipped, generated = clip.load_clip(path), motions.get(name)
  assert shipped.character == "biped" and shipped.period == generated.period
  # 1e-7 as the quadruped's: the joint velocities are central differences of the inverse
  # kinematics, 2e-9 apart between numpy releases.
  for key in clip.ARRAY_KEYS:
    np.testing.assert_allclose(shipped.samples[key], generated.samples[key], atol=1e-7, err_msg=key)


def test_gait_parameters_refuse_nonsense():
  with pytest.raises(ValueError, match="speed must be 0"):
    biped_gait.BipedGaitParameters(name="x", period=1.0, speed=1.0, duty=1.0)
  with pytest.raises(ValueError, match="flat_start <= flat_end"):
    biped_gait.BipedGaitParameters(name="x", period=1.0, flat_start=0.6, flat_end=0.5)
  with pytest.raises(ValueError, match="toe_off_rate must be in"):
    biped_gait.BipedGaitParameters(name="x", period=1.0, toe_off_rate=4.0)
  with pytest.raises(ValueError, match="unknown biped motion 'biped_hop'"):
    biped_gait.parameters("biped_hop")


def test_a_toe_off_with_a_rate_leaves_the_ground_rising_and_the_knee_folds():
  """`toe_off_rate`: the toe roll ends moving, the swing carries the ankle's velocity on
  (no jump in it at lift-off), and the trailing knee no longer straightens in the flight."""
  import dataclasses

  # 2 cm lower than the built-in: the leg straighter at lift-off reaches no further.
  jog = dataclasses.replace(biped_gait.parameters("biped_jog"), pelvis_height=0.86)
  knee = biped_gait.BipedGait(jog).character.joint_names.index("left_knee")
  liftoff, h = jog.duty, 1e-4  # the left foot's lift-off; a phase step
  for rate, folds in ((0.0, False), (2.0, True)):
    gait = biped_gait.BipedGait(dataclasses.replace(jog, toe_off_rate=rate))

    def ankle(phase, gait=gait):
      centre, pitch = gait._foot(np.asarray(phase), 0)
      return gait._ankle(centre, pitch)

    before = (ankle(liftoff - h) - ankle(liftoff - 2 * h)) / (h * jog.period)
    after = (ankle(liftoff + 2 * h) - ankle(liftoff + h)) / (h * jog.period)
    np.testing.assert_allclose(before, after, atol=0.05)  # m/s: no jump at lift-off
    assert (before[2] > 0.5) == folds  # rising as it leaves the ground
    flight = gait.joint_angles(np.linspace(liftoff, 0.5, 20))[:, knee]
    assert (flight.min() >= flight[0] - 1e-3) == folds  # never straighter than at lift-off


# ---- the batched engine --------------------------------------------------------------


def test_biped_steps_in_the_batched_engine():
  env = BatchedQuadrupedEnv(num_worlds=4, motion="biped_walk", seed=0)
  assert env.character is characters.get("biped")
  assert env.action_spec.shape == (4, 21)
  size = observations.layout("biped").size
  td = env.reset()
  assert td["observation"].shape == (4, size)
  for _ in range(8):
    td["action"] = torch.zeros(4, 21)
    td = env.step(td)["next"]
    assert np.all(np.isfinite(td["observation"].numpy()))
    assert np.all(np.isfinite(td["reward"].numpy()))
  assert env.divergence_count == 0
  env.close()


def test_biped_stands_two_seconds_under_the_reference_pd_targets():
  env = BatchedQuadrupedEnv(4, "biped_stand", EnvConfig(max_episode_steps=200), seed=0)
  td = env.reset()
  steps = round(2.0 / env.control_timestep)
  rewards = []
  for _ in range(steps):
    td["action"] = torch.zeros(4, 21)
    td = env.step(td)["next"]
    rewards.append(td["reward"].numpy().ravel())
    assert not td["done"].any()
  assert env.fall_count == 0
  heights = env.physics.qpos[:, env.index.root_qpos.start + 2]
  assert np.all(heights > 0.85)
  assert np.mean(rewards) > 0.9
  env.close()


def test_a_biped_template_trains_and_acts_on_its_21_joints(tmp_path, tiny_template_ppo, tiny_run):
  from tmt_dmc.templates import ppo  # noqa: PLC0415 - only this test trains
  from tmt_dmc.templates.controller import TemplateController  # noqa: PLC0415

  config = tiny_template_ppo.replace(motion="biped_stand")
  template = TemplateController(ppo.train(config, str(tmp_path), tiny_run(64)))
  env = BatchedQuadrupedEnv(num_worlds=3, motion="biped_stand")
  observation = env.reset()["observation"]
  assert observation.shape == (3, observations.layout(characters.get("biped")).size)
  assert template.act(observation).shape == (3, 21)
  assert template.value(observation).shape == (3,)
  # Its video episode reads the biped's own observation layout: two feet touching or not
  # (the dog's layout read four numbers from elsewhere, and the footfall plot showed both
  # feet always down).
  from tmt_dmc.templates import video  # noqa: PLC0415

  episode = video.run_episode(template, seconds=0.3, push_dv=0.0, render_frames=False)
  assert episode["contacts"].shape[1] == 2
  assert set(np.unique(episode["contacts"])) <= {0.0, 1.0}


def test_the_baselines_take_the_bipeds_joints_and_feet(tmp_path, tiny_template_ppo, tiny_run):
  """Motion Imitation and the Gating Network size their observations, actions and
  references by the vocabulary's character, not the dog's 12 joints and 4 feet."""
  from tmt_dmc.baselines import gating, motion_imitation  # noqa: PLC0415
  from tmt_dmc.templates import ppo  # noqa: PLC0415
  from tmt_dmc.templates.controller import TemplateController  # noqa: PLC0415

  vocabulary = ["biped_walk", "biped_stand"]
  biped = characters.get("biped")
  size = observations.layout(biped).size
  config = motion_imitation.default_config(vocabulary)
  assert config["observation_size"] == size + 2 * len(vocabulary) + 1
  actor, _, _ = motion_imitation.make_networks(config)
  td = TensorDict({"observation": torch.zeros(2, config["observation_size"])}, batch_size=[2])
  assert actor(td)["action"].shape == (2, biped.num_joints)
  stitched = motion_imitation.StitchedReference(vocabulary, num_worlds=3)
  reference = stitched.reference()
  assert reference["joint_angles"].shape == (3, biped.num_joints)
  assert reference["foot_positions"].shape == (3, biped.num_feet, 3)
  assert reference["foot_contacts"].shape == (3, biped.num_feet)
  template = TemplateController(
    ppo.train(tiny_template_ppo.replace(motion="biped_stand"), str(tmp_path), tiny_run(64))
  )
  mix = gating.ExpertMix({"biped_stand": template}, ["biped_stand"])
  assert mix.observation_shapes() == {
    "observation": (size + 1,),
    "expert_targets": (1, biped.num_joints),
  }
