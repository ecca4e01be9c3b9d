"""Tests for the motion vocabulary: kinematics, the gait generator, `Motion` and clips.

Exactness checks run on the generator (`Gait`); the tabulated `Motion`s that training
code uses are checked against the issue's bars (stance slip under 1 cm per cycle, stance
feet within 5 mm of the ground, IK within 1 mm, also against MuJoCo).
"""

import os

import numpy as np
import pytest
from dm_control import mjcf
from dm_control.locomotion.arenas import floors

from tmt_dmc import motions
from tmt_dmc.motions import clip, export, gait, kinematics, library
from tmt_dmc.sim import env as batched_env
from tmt_dmc.templates import checkpoint, fidelity
from tmt_dmc.walkers import quadruped
from tmt_dmc.walkers.quadruped import FOOT_RADIUS, LEGS, Quadruped

ALL = motions.MOTIONS
# The built-ins whose tables are the generator's (the recorded ones are a template's cycles).
GENERATED = tuple(m for m in ALL if m not in motions.RECORDED_MOTIONS)
LOWER = np.tile([-0.863, -1.0, -2.818], 4)
UPPER = np.tile([0.863, 2.6, -0.888], 4)
# Phases for dense checks: fine enough to see every contact event of every motion.
DENSE = np.arange(4000) / 4000
LEG = {leg: i for i, leg in enumerate(LEGS)}


def generator(name):
  return gait.Gait(motions.parameters(name))


def table(name):
  """The built-in's tabulated cycles as the generator makes them: what `motions.get`
  serves, but for the recorded built-ins (a template's own averaged cycles, checked in
  `test_the_recorded_canter_*`), which hold none of the generator's exact geometry."""
  if name in motions.RECORDED_MOTIONS:
    return motions.builtin(name, generate=True)
  return motions.get(name)


@pytest.fixture(scope="module")
def mujoco_scene():
  """The walker on a floor, with dm_control's free joint: qpos = 7 root + 12 joints."""
  arena = floors.Floor()
  walker = Quadruped()
  arena.add_free_entity(walker)
  physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
  yield physics, walker
  physics.free()


def stance_runs(contacts):
  """Index arrays of each contiguous stance run of one leg over a cycle, wrapping."""
  count = len(contacts)
  if contacts.all():
    return [np.arange(count)]
  start = int(np.argmin(contacts))  # a swing sample: runs never straddle it
  order = (start + np.arange(count)) % count
  rolled = contacts[order]
  edges = np.flatnonzero(np.diff(rolled.astype(int))) + 1
  return [run for run in np.split(order, edges) if contacts[run[0]]]


def world_feet(motion_or_gait, phases):
  """Foot positions in the world over one cycle, with the root's travel added."""
  root = motion_or_gait.root_position(phases)
  feet = motion_or_gait.foot_positions(phases)
  return feet + (root * np.array([1.0, 1.0, 0.0]))[..., None, :]


def max_stance_slip(motion_or_gait, phases):
  """Largest per-leg, per-stance spread (m) of a stance foot's world position."""
  contacts = motion_or_gait.foot_contacts(phases)
  world = world_feet(motion_or_gait, phases)
  stride = motion_or_gait.speed * motion_or_gait.period
  worst = 0.0
  for leg in range(len(LEGS)):
    for run in stance_runs(contacts[:, leg]):
      positions = world[run, leg].copy()
      # A run that wraps past phase 1 continues one stride further on.
      positions[:, 0] += np.concatenate([[0], np.cumsum(np.diff(run) < 0)]) * stride
      worst = max(worst, float(np.max(np.ptp(positions, axis=0))))
  return worst


def touchdowns(contacts, phases):
  """Per leg, the phases at which the foot goes from swing to stance."""
  previous = np.roll(contacts, 1, axis=0)
  return [phases[contacts[:, leg] & ~previous[:, leg]] for leg in range(contacts.shape[1])]


# ---- the vocabulary ------------------------------------------------------------------


def test_vocabulary_is_the_papers_and_the_growth_gaits():
  assert motions.MOTIONS == ("trot", "canter", "jump", "pace", "stand", "sit", "walk", "pronk")
  assert set(motions.MOTIONS) <= set(motions.names("quadruped"))
  for name in ALL:
    motion = motions.get(name)
    assert isinstance(motion, motions.Motion)
    assert motion.name == name
    assert motion.period > 0.0
  assert motions.get("trot") is motions.get("trot")  # cached, read-only


@pytest.mark.parametrize(
  "name, period, speed",
  [
    ("trot", 0.48, 1.0),
    ("pace", 0.64, 0.8),
    ("canter", 0.44, 1.8),
    ("jump", 2.0 * 1.6 / 9.81 + 0.15, 2.4),
    ("stand", 2.0, 0.0),
    ("sit", 2.0, 0.0),
    ("walk", 0.8, 0.5),
    ("pronk", 0.18 + 2.0 * 0.9 / 9.81, 0.6),
  ],
)
def test_periods_and_speeds(name, period, speed):
  motion = motions.get(name)
  assert motion.period == pytest.approx(period)
  assert motion.speed == pytest.approx(speed, abs=1e-4)
  # A cycle on, the root is one stride ahead (a balanced root starts off the origin).
  stride = generator(name).root_position(1.0)[0] - generator(name).root_position(0.0)[0]
  assert stride == pytest.approx(speed * period, abs=1e-12)
  end = motion.root_position(np.nextafter(1.0, 0.0))
  assert end[0] == pytest.approx(motion.speed * motion.period, abs=1e-9)


def test_unknown_motion_lists_the_valid_names():
  with pytest.raises(ValueError, match="gallop") as error:
    motions.get("gallop")
  for name in ALL:
    assert name in str(error.value)


# ---- shapes, phases ------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_queries_have_the_right_shapes_and_are_finite(name):
  motion = motions.get(name)
  for phases in (np.linspace(0.0, 0.999, 7), np.full((2, 3), 0.25)):
    batch = phases.shape
    expected = {
      "joint_angles": batch + (12,),
      "joint_velocities": batch + (12,),
      "root_height": batch,
      "root_orientation": batch + (4,),
      "root_velocity": batch + (3,),
      "root_angular_velocity": batch + (3,),
      "foot_positions": batch + (4, 3),
      "foot_contacts": batch + (4,),
      "root_position": batch + (3,),
    }
    for method, shape in expected.items():
      value = getattr(motion, method)(phases)
      assert value.shape == shape, method
      assert np.all(np.isfinite(value)), method
    assert motion.foot_contacts(phases).dtype == np.bool_
    state = motion.state(phases)
    for key in clip.ARRAY_KEYS[1:]:
      np.testing.assert_array_equal(state[key], getattr(motion, key)(phases), err_msg=key)
  assert motion.joint_angles(0.3).shape == (12,)
  assert motion.root_height(0.3).shape == ()
  np.testing.assert_allclose(np.linalg.norm(motion.root_orientation(DENSE), axis=-1), 1.0)


@pytest.mark.parametrize("bad", [1.0, -0.1, np.nan, np.inf, [0.2, 1.5], "half"])
def test_phase_outside_the_cycle_is_refused(bad):
  motion = motions.get("trot")
  with pytest.raises(ValueError, match=r"\[0, 1\)"):
    motion.joint_angles(bad)
  with pytest.raises(ValueError, match=r"\[0, 1\)"):
    motions.check_phase(bad)


def test_check_phase_passes_valid_phases_through():
  np.testing.assert_array_equal(motions.check_phase([0.0, 0.5]), [0.0, 0.5])
  assert motions.check_phase(0.25).dtype == np.float64


# ---- cycles close, tables agree with the generator ----------------------------------


@pytest.mark.parametrize("name", ALL)
def test_cycle_closes(name):
  cycle = generator(name)
  almost_one = 1.0 - 1e-9
  for method in ("joint_angles", "foot_positions", "root_orientation", "joint_velocities"):
    start, end = getattr(cycle, method)(0.0), getattr(cycle, method)(almost_one)
    np.testing.assert_allclose(end, start, atol=1e-5, err_msg=method)
  assert cycle.root_position(almost_one)[2] == pytest.approx(cycle.root_position(0.0)[2], abs=1e-7)
  motion = motions.get(name)
  np.testing.assert_allclose(motion.joint_angles(almost_one), motion.joint_angles(0.0), atol=1e-6)


@pytest.mark.parametrize("name", GENERATED)
def test_table_interpolates_the_generator(name):
  motion, cycle = motions.get(name), generator(name)
  phases = (np.arange(500) + 0.37) / 500
  np.testing.assert_allclose(motion.joint_angles(phases), cycle.joint_angles(phases), atol=0.02)
  np.testing.assert_allclose(motion.foot_positions(phases), cycle.foot_positions(phases), atol=3e-3)
  # The table's root starts at the origin in x and y; a balanced generator's a little off it.
  start = cycle.root_position(0.0) * np.array([1.0, 1.0, 0.0])
  np.testing.assert_allclose(
    motion.root_position(phases), cycle.root_position(phases) - start, atol=1e-4
  )
  grid = motion.samples["phase"]
  np.testing.assert_array_equal(motion.foot_contacts(grid), cycle.foot_contacts(grid))


@pytest.mark.parametrize("name", ALL)
def test_velocities_are_the_derivatives(name):
  cycle = generator(name)
  phases = (np.arange(200) + 0.5) / 200
  step = 1e-4
  contacts = cycle.foot_contacts(phases - step) == cycle.foot_contacts(phases + step)
  smooth = contacts.all(axis=-1)  # away from the kinks at lift-off and touchdown
  numeric = (cycle.joint_angles(phases + step) - cycle.joint_angles(phases - step)) / (
    2 * step * cycle.period
  )
  np.testing.assert_allclose(cycle.joint_velocities(phases)[smooth], numeric[smooth], atol=2e-3)
  motion = table(name)
  assert np.mean(motion.samples["root_velocity"][:, 0]) == pytest.approx(
    motion.speed, rel=1e-3, abs=1e-9
  )
  pitch_rate = motion.root_angular_velocity(phases)[:, 1]
  numeric_pitch = (cycle.root_pitch(phases + step) - cycle.root_pitch(phases - step)) / (
    2 * step * cycle.period
  )
  np.testing.assert_allclose(pitch_rate, numeric_pitch, atol=0.05)


# ---- feet: no sliding, on the ground, the footfall patterns -------------------------


@pytest.mark.parametrize("name", ALL)
def test_stance_feet_do_not_slide(name):
  # The generator is exact; the interpolated table is held to the 1 cm.
  assert max_stance_slip(generator(name), DENSE) < 1e-9
  assert max_stance_slip(table(name), DENSE) < 0.01


@pytest.mark.parametrize("name", ALL)
def test_stance_feet_stand_on_the_ground_and_swing_feet_clear_it(name):
  cycle = generator(name)
  contacts = cycle.foot_contacts(DENSE)
  height = cycle.foot_positions(DENSE)[..., 2]
  np.testing.assert_allclose(height[contacts], FOOT_RADIUS, atol=1e-12)
  assert np.all(height[~contacts] >= FOOT_RADIUS - 1e-9)
  motion = table(name)
  table_contacts = motion.foot_contacts(DENSE)
  table_height = motion.foot_positions(DENSE)[..., 2]
  assert np.all(np.abs(table_height[table_contacts] - FOOT_RADIUS) < 0.005)


def test_trot_moves_diagonal_pairs_together():
  contacts = motions.get("trot").foot_contacts(DENSE)
  np.testing.assert_array_equal(contacts[:, LEG["front_left"]], contacts[:, LEG["hind_right"]])
  np.testing.assert_array_equal(contacts[:, LEG["front_right"]], contacts[:, LEG["hind_left"]])
  assert np.any(contacts[:, LEG["front_left"]] != contacts[:, LEG["front_right"]])
  np.testing.assert_allclose(contacts.mean(axis=0), 0.6, atol=0.01)
  assert np.all(contacts.sum(axis=1) >= 2)  # a walking trot: never in the air


def test_pace_moves_lateral_pairs_together():
  contacts = motions.get("pace").foot_contacts(DENSE)
  np.testing.assert_array_equal(contacts[:, LEG["front_left"]], contacts[:, LEG["hind_left"]])
  np.testing.assert_array_equal(contacts[:, LEG["front_right"]], contacts[:, LEG["hind_right"]])
  assert np.any(contacts[:, LEG["front_left"]] != contacts[:, LEG["front_right"]])
  np.testing.assert_allclose(contacts.mean(axis=0), 0.6, atol=0.01)


def test_canter_has_three_beats_and_a_suspension():
  contacts = table("canter").foot_contacts(DENSE)
  downs = touchdowns(contacts, DENSE)
  assert all(len(d) == 1 for d in downs), downs
  times = {leg: float(downs[LEG[leg]][0]) for leg in LEGS}
  beats = sorted({round(t, 2) for t in times.values()})
  assert len(beats) == 3, times
  # Hind right leads, then hind left with front right, then front left (in cycle order).
  after = {leg: (t - times["hind_right"]) % 1.0 for leg, t in times.items()}
  assert after["hind_left"] == pytest.approx(after["front_right"], abs=1e-3)
  assert 0.0 < after["hind_left"] < after["front_left"] < 1.0
  suspension = ~contacts.any(axis=1)
  assert 0.15 < suspension.mean() < 0.4


def test_jump_has_a_flight_phase_and_lands_on_all_four_together():
  motion = motions.get("jump")
  contacts = motion.foot_contacts(DENSE)
  flight = ~contacts.any(axis=1)
  assert 0.6 < flight.mean() < 0.75
  assert contacts[0].all(), "phase 0 is mid-stance, all four feet down"
  downs = touchdowns(contacts, DENSE)
  assert len({downs[LEG[leg]][0] for leg in LEG}) == 1, "all four land at once"


def test_jump_flight_is_ballistic_and_its_apex_reachable():
  cycle = generator("jump")
  contacts = cycle.foot_contacts(DENSE)
  airborne = DENSE[~contacts.any(axis=1)]
  inner = airborne[5:-5]
  step = 1e-4
  height = lambda p: cycle.root_position(p)[..., 2]  # noqa: E731
  acceleration = (height(inner + step) - 2 * height(inner) + height(inner - step)) / (
    step * cycle.period
  ) ** 2
  np.testing.assert_allclose(acceleration, -gait.GRAVITY, atol=1e-3)
  flight_time = (len(airborne) / len(DENSE)) * cycle.period
  apex = float(np.max(height(DENSE)))
  takeoff = float(height(airborne[0]))
  # Equal takeoff and landing heights: the rise is g t^2 / 8 for a flight of t seconds.
  assert apex - takeoff == pytest.approx(gait.GRAVITY * flight_time**2 / 8, rel=0.02)
  assert 0.1 <= apex - quadruped.STAND_HEIGHT <= 0.25
  forward = (cycle.root_position(inner + step)[:, 0] - cycle.root_position(inner - step)[:, 0]) / (
    2 * step * cycle.period
  )
  np.testing.assert_allclose(forward, forward[0], rtol=1e-6)  # no horizontal force in the air


def test_walk_is_a_four_beat_lateral_sequence_on_three_feet_or_four():
  motion = motions.get("walk")
  contacts = motion.foot_contacts(DENSE)
  down = contacts.sum(axis=1)
  assert np.all(down >= 3), "a walk never has fewer than three feet down"
  assert (down == 3).mean() > 0.5  # most of the cycle on three, the rest on four
  np.testing.assert_allclose(fidelity.duty(contacts[:, None]), 0.77, atol=0.01)
  assert fidelity.flight(contacts[:, None]) == 0.0
  downs = touchdowns(contacts, DENSE)
  assert all(len(d) == 1 for d in downs), downs
  # Lateral sequence: hind left, front left, hind right, front right, a quarter apart.
  order = ("hind_left", "front_left", "hind_right", "front_right")
  times = [float(downs[LEG[leg]][0]) for leg in order]
  np.testing.assert_allclose(np.diff(times) % 1.0, 0.25, atol=1e-3)
  slowest = min(motions.get(n).speed for n in ALL if motions.get(n).speed > 0.0)
  assert motion.speed == slowest


def test_pronk_lands_and_leaves_on_all_four_together_with_a_flight():
  motion = motions.get("pronk")
  contacts = motion.foot_contacts(DENSE)
  assert np.all(contacts.all(axis=1) | ~contacts.any(axis=1)), "all four feet together"
  assert contacts[0].all(), "phase 0 is mid-stance"
  flight = fidelity.flight(contacts[:, None])
  assert 0.45 < flight < 0.55
  np.testing.assert_allclose(fidelity.duty(contacts[:, None]), 1.0 - flight, atol=1e-9)
  downs = touchdowns(contacts, DENSE)
  assert len({downs[LEG[leg]][0] for leg in LEG}) == 1
  # Balanced: the whole body's centre of mass flies a ballistic arc (the root moves against
  # the legs); the fitted correction rings at the flight's ends, so the middle three
  # quarters are judged.
  cycle = generator("pronk")
  airborne = DENSE[~contacts.any(axis=1)]
  inner = airborne[len(airborne) // 8 : -len(airborne) // 8]
  step = 1e-3
  below, at, above = (centre_of_mass(cycle, inner + shift) for shift in (-step, 0.0, step))
  acceleration = (above[:, 2] - 2 * at[:, 2] + below[:, 2]) / (step * cycle.period) ** 2
  assert np.mean(np.abs(acceleration + gait.GRAVITY)) < 0.5
  assert np.median(acceleration) == pytest.approx(-gait.GRAVITY, abs=0.05)
  forward = (above[:, 0] - below[:, 0]) / (2 * step * cycle.period)
  np.testing.assert_allclose(forward, forward[0], rtol=2e-3)  # no horizontal force in the air


def centre_of_mass(cycle, phase):
  """(K, 3) the whole body's centre of mass of a `gait.Gait` at phases, in the world."""
  from tmt_dmc.characters.biped_legs import rotation_y
  from tmt_dmc.motions import balance

  offsets = balance.centre_of_mass_offsets("quadruped", cycle.joint_angles(phase))
  turned = np.einsum("kij,kj->ki", rotation_y(cycle.root_pitch(phase)), offsets)
  return cycle.root_position(phase) + turned


@pytest.mark.parametrize("name", ["stand", "sit"])
def test_stationary_motions_keep_all_four_feet_down(name):
  motion = motions.get(name)
  assert motion.foot_contacts(DENSE).all()
  assert motion.speed == 0.0
  np.testing.assert_allclose(motion.root_position(DENSE)[:, :2], 0.0, atol=1e-12)


def test_stand_is_the_home_pose():
  angles = motions.get("stand").joint_angles(DENSE)
  np.testing.assert_allclose(angles, np.tile(quadruped.STAND_JOINTS, (len(DENSE), 4)), atol=0.02)


def test_sit_lowers_the_rear_with_nose_up():
  cycle = generator("sit")
  pitch = cycle.root_pitch(DENSE)
  assert np.all((np.radians(25) <= -pitch) & (-pitch <= np.radians(35)))  # nose up
  hind_hips = cycle.hip_positions(DENSE)[:, 2:, 2]
  front_hips = cycle.hip_positions(DENSE)[:, :2, 2]
  assert np.all(hind_hips < front_hips - 0.1)


# ---- joint ranges, ground clearance of non-foot parts --------------------------------


@pytest.mark.parametrize("name", ALL)
def test_joint_references_stay_inside_the_joint_ranges(name):
  angles = generator(name).joint_angles(DENSE)
  margin = 0.05
  assert np.all(angles >= LOWER + margin), np.min(angles - LOWER, axis=0)
  assert np.all(angles <= UPPER - margin), np.min(UPPER - angles, axis=0)


# The jump's legs fold deepest in its crouch: knees 4.9 cm above the ground at its nominal
# stride and 3.66 cm at its longest (3.0 m/s), the knee's capsule 1.4 cm thick, so about
# 3 cm clear; under the 5 cm the other motions keep.
KNEE_MARGIN = {"jump": 0.035}


# Each motion at its nominal stride, and a stride-scaled one at each of its strides.
STRIDES = [(name, None) for name in ALL] + [
  (name, speed) for name in ALL for speed in motions.stride_speeds(name)
]


@pytest.mark.parametrize("name,speed", STRIDES)
def test_only_the_feet_touch_the_ground(mujoco_scene, name, speed):
  # Posed kinematically along the reference, no torso, head, thigh or knee may touch the
  # ground (the walker counts that as a fall); knees and the torso keep a margin.
  physics, walker = mujoco_scene
  motion = table(name)
  phases = np.arange(120) / 120
  touch = physics.bind(walker.fall_touch_sensors)
  torso_site = walker.mjcf_model.find("site", "torso_touch")
  box = physics.bind(torso_site).size
  corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * box
  calves = [walker.mjcf_model.find("body", f"{leg}_calf") for leg in LEGS]
  feet = {physics.bind(geom).element_id for geom in walker.foot_geoms}
  floor = physics.model.name2id("groundplane", "geom")
  for phase in phases:
    physics.data.qpos[:] = np.concatenate(
      [
        [0.0, 0.0, motion.root_height(phase, speed)],
        motion.root_orientation(phase, speed),
        motion.joint_angles(phase, speed),
      ]
    )
    physics.forward()
    for contact in physics.data.contact[: physics.data.ncon]:
      pair = {contact.geom1, contact.geom2}
      assert floor in pair and pair - {floor} <= feet, (name, phase, pair)
    assert not np.any(touch.sensordata > 0.0), (name, phase)
    knees = physics.bind(calves).xpos[:, 2]
    assert np.all(knees > KNEE_MARGIN.get(name, 0.05)), (name, phase, knees)
    site = physics.bind(torso_site)
    corner_heights = site.xpos[2] + corners @ site.xmat.reshape(3, 3)[2]
    assert np.min(corner_heights) > 0.03, (name, phase)


# ---- kinematics ---------------------------------------------------------------------


def random_leg_angles(count, seed):
  rng = np.random.default_rng(seed)
  angles = rng.uniform(LOWER[:3], UPPER[:3], size=(count, 3))
  # The IK's branch: the foot below the abduction axis in the leg's plane.
  hip, knee = angles[:, 1], angles[:, 2]
  below = -np.cos(hip) - np.cos(hip + knee) < -0.05
  return angles[below]


@pytest.mark.parametrize("leg", LEGS)
def test_leg_ik_inverts_leg_fk(leg):
  angles = random_leg_angles(2000, seed=LEG[leg])
  recovered = kinematics.leg_ik(leg, kinematics.leg_fk(leg, angles))
  np.testing.assert_allclose(recovered, angles, atol=1e-9)
  single = kinematics.leg_ik(leg, kinematics.leg_fk(leg, angles[0]))
  assert single.shape == (3,)


def test_forward_kinematics_matches_mujoco(mujoco_scene):
  physics, walker = mujoco_scene
  rng = np.random.default_rng(7)
  feet = physics.bind(walker.foot_geoms)
  for _ in range(20):
    angles = rng.uniform(LOWER, UPPER)
    root = np.array([0.3, -0.2, 0.6])
    physics.data.qpos[:] = np.concatenate([root, [1.0, 0.0, 0.0, 0.0], angles])
    physics.forward()
    np.testing.assert_allclose(kinematics.forward_kinematics(angles) + root, feet.xpos, atol=1e-9)


@pytest.mark.parametrize("name", ALL)
def test_motion_ik_round_trips_within_a_millimetre(mujoco_scene, name):
  cycle = generator(name)
  targets = cycle.foot_positions_in_torso(DENSE)
  own = kinematics.forward_kinematics(cycle.joint_angles(DENSE))
  assert np.max(np.abs(own - targets)) < 1e-9
  # Against MuJoCo, on the interpolated table that training code reads.
  physics, walker = mujoco_scene
  motion = table(name)
  feet = physics.bind(walker.foot_geoms)
  worst = 0.0
  for phase in (np.arange(48) + 0.29) / 48:
    physics.data.qpos[:] = np.concatenate(
      [
        [0.0, 0.0, motion.root_height(phase)],
        motion.root_orientation(phase),
        motion.joint_angles(phase),
      ]
    )
    physics.forward()
    worst = max(worst, float(np.max(np.abs(feet.xpos - motion.foot_positions(phase)))))
  assert worst < 1e-3


def test_ik_refuses_unreachable_targets_naming_the_leg():
  with pytest.raises(ValueError, match=r"hind_left.*0\.6.*reaches"):
    kinematics.leg_ik("hind_left", [-0.19, 0.13, -0.6])
  with pytest.raises(ValueError, match="front_right.*lateral offset"):
    kinematics.leg_ik("front_right", [0.19, -0.05, 0.0])
  with pytest.raises(ValueError, match="shape"):
    kinematics.leg_ik("front_left", np.zeros((3, 2)))
  with pytest.raises(ValueError, match="unknown leg"):
    kinematics.leg_fk("middle_left", [0.0, 0.9, -1.8])
  with pytest.raises(ValueError, match="shape"):
    kinematics.inverse_kinematics(np.zeros((4, 2)))


def test_unreachable_gait_says_which_motion():
  params = motions.GaitParameters(name="tall", period=1.0, body_height=0.6)
  with pytest.raises(ValueError, match="'tall'.*reaches"):
    gait.Gait(params).joint_angles(0.0)


def test_gait_parameters_are_validated():
  with pytest.raises(ValueError, match="duty"):
    motions.GaitParameters(name="x", period=1.0, speed=1.0, duty=1.0)
  with pytest.raises(ValueError, match="period"):
    motions.GaitParameters(name="x", period=0.0)
  with pytest.raises(ValueError, match="touchdown_phases"):
    motions.GaitParameters(name="x", period=1.0, touchdown_phases=(0.0, 0.5))
  with pytest.raises(ValueError, match="strictly increasing"):
    motions.GaitParameters(name="x", period=1.0, height_knots=((0.5, 0.3, 0.0), (0.2, 0.3, 0.0)))
  with pytest.raises(ValueError, match="missing"):
    motions.GaitParameters(name="x", period=1.0, duty={"front_left": 0.5})
  params = motions.GaitParameters(name="x", period=1.0, duty=0.5, speed=0.5)
  assert params.duty == (0.5,) * 4 and params.stride_length == 0.5


# ---- clips --------------------------------------------------------------------------


def test_save_load_round_trip_is_exact(tmp_path):
  motion = motions.get("canter")
  path = tmp_path / "canter.npz"
  clip.save_clip(motion, path)
  loaded = clip.load_clip(path)
  assert (loaded.name, loaded.period, loaded.speed) == (motion.name, motion.period, motion.speed)
  for key in clip.ARRAY_KEYS:
    np.testing.assert_array_equal(loaded.samples[key], motion.samples[key], err_msg=key)
    assert loaded.samples[key].dtype == motion.samples[key].dtype
  phases = np.linspace(0.0, 0.99, 33)
  np.testing.assert_array_equal(loaded.joint_angles(phases), motion.joint_angles(phases))
  assert os.listdir(tmp_path) == ["canter.npz"]


@pytest.mark.parametrize("name", GENERATED)
def test_shipped_clips_match_the_generator(name):
  """`motions.get` reads the built-ins from the shipped clips: they must be the generator's
  cycles (up to the last bits of finite differences, which differ between CPUs)."""
  read, built = motions.get(name), motions.builtin(name, generate=True)
  nominal_speed = motions.parameters(name).speed
  for generated in getattr(built, "cycles", (built,)):
    nominal = abs(generated.speed - nominal_speed) < 1e-6
    path = clip.clip_path(name, None if nominal else generated.speed)
    assert os.path.getsize(path) <= 200 * 1024
    shipped = clip.load_clip(path)
    assert shipped.period == generated.period and shipped.name == name
    for key in clip.ARRAY_KEYS:
      np.testing.assert_allclose(
        shipped.samples[key], generated.samples[key], atol=1e-7, err_msg=f"{path}: {key}"
      )
  assert checkpoint.motion_hash(read) == checkpoint.motion_hash(built)
  # The range is factors of the mean speed, a sum over the samples whose last bits depend on
  # numpy's summation order (1e-12 apart between numpy releases).
  np.testing.assert_allclose(read.speed_range, built.speed_range, rtol=1e-9)


def test_a_motion_s_own_speed_range_is_its_directive_range_and_survives_its_clip(tmp_path):
  trot = motions.get("trot")
  np.testing.assert_allclose(trot.speed_range, [0.75, 1.25])
  np.testing.assert_allclose(batched_env.directive_range(trot)[0], [0.75, -0.5])
  narrow = motions.Motion("trot", trot.period, trot.samples, speed_range=(0.9, 1.1))
  low, high = batched_env.directive_range(narrow)
  np.testing.assert_allclose([low[0], high[0]], [0.9, 1.1])
  clip.save_clip(narrow, tmp_path / "narrow.npz")
  np.testing.assert_allclose(clip.load_clip(tmp_path / "narrow.npz").speed_range, [0.9, 1.1])
  # The default range is not written, so the shipped clips stay as they were.
  assert "speed_range" not in clip.clip_arrays(trot)
  with pytest.raises(ValueError, match=r"in place has the speed range \(0, 0\)"):
    stand = motions.get("stand")
    motions.Motion("stand", stand.period, stand.samples, speed_range=(0.0, 0.5))


def test_export_writes_loadable_clips(tmp_path):
  (path,) = export.export(str(tmp_path / "clips"), names=("stand",), num_samples=16)
  loaded = clip.load_clip(path)
  assert loaded.name == "stand" and loaded.num_samples == 16

  assert "canter" not in export.GENERATED_MOTIONS
  with pytest.raises(ValueError, match="canter: the package's clip is a recorded reference"):
    export.export(clip.CLIPS_DIR, names=("stand", "canter"))


# ---- the recorded built-ins ----------------------------------------------------------


def test_the_recorded_canter_is_what_the_shipped_template_was_trained_on():
  recorded, generated = motions.get("canter"), motions.builtin("canter", generate=True)
  assert isinstance(recorded, motions.StrideScaledMotion) and recorded.name == "canter"
  assert not recorded.shared_footfalls  # each speed's own touchdowns and lift-offs
  np.testing.assert_allclose(recorded.speeds, motions.stride_speeds("canter"), atol=1e-9)
  np.testing.assert_allclose(recorded.speed_range, generated.speed_range, rtol=1e-9)
  assert recorded.period == generated.period
  shipped = checkpoint.load(checkpoint.shipped_path("canter"))["metadata"]["motion_hash"]
  assert checkpoint.motion_hash(recorded) == shipped
  assert checkpoint.motion_hash(generated) != shipped


@pytest.mark.parametrize("speed", motions.stride_speeds("canter"))
def test_the_recorded_canter_holds_its_speed_flies_once_a_cycle_and_stands_on_the_ground(speed):
  motion = motions.get("canter")
  forward = motion.root_velocity(DENSE, speed)[:, 0]
  assert np.mean(forward) == pytest.approx(speed, rel=1e-6)
  contacts = motion.foot_contacts(DENSE, speed)
  airborne = ~contacts.any(axis=1)
  # One suspension a cycle, as the walker ran it: 0.14-0.16 of the cycle at these speeds.
  assert 0.1 < airborne.mean() < 0.25
  assert np.count_nonzero(airborne & ~np.roll(airborne, 1)) == 1
  assert np.all((contacts.mean(axis=0) > 0.3) & (contacts.mean(axis=0) < 0.45))
  # Averaged over worlds, a stance foot stays within the ground's sinking and the
  # touchdowns' spread of it; swing feet clear it but for the same spread.
  height = motion.foot_positions(DENSE, speed)[..., 2] - FOOT_RADIUS
  assert np.all(np.abs(height[contacts]) < 0.025)
  assert np.all(height[~contacts] > -0.015)


def test_a_recorded_built_in_reads_only_its_own_stride_family(monkeypatch, tmp_path):
  monkeypatch.setattr(motions, "clip_path", lambda name, speed=None: str(tmp_path / "c.npz"))
  with pytest.raises(FileNotFoundError, match="no recorded reference of the built-in 'canter'"):
    motions.builtin("canter")
  clip.save_clip(motions.get("trot"), tmp_path / "c.npz")
  with pytest.raises(ValueError, match=r"expected the recorded stride family of 'canter' at "):
    motions.builtin("canter")


def write_clip(path, **changes):
  """A valid clip (the trot's), with some arrays replaced or (None) removed."""
  motion = motions.get("trot")
  arrays = {key: motion.samples[key] for key in clip.ARRAY_KEYS}
  arrays.update(name=np.array("trot"), period=np.array(0.48), format_version=np.array(1))
  for key, value in changes.items():
    if value is None:
      arrays.pop(key)
    else:
      arrays[key] = value
  np.savez(path, **arrays)
  return path


def bad_phase():
  phase = motions.get("trot").samples["phase"].copy()
  phase[[10, 11]] = phase[[11, 10]]
  return phase


def with_nan(key):
  value = motions.get("trot").samples[key].copy()
  value.flat[5] = np.nan
  return value


@pytest.mark.parametrize(
  "changes, message",
  [
    ({"joint_angles": None}, "missing.*joint_angles"),
    ({"format_version": None}, "missing.*format_version"),
    ({"joint_angles": np.zeros((240, 11))}, r"joint_angles.*\(240, 12\)"),
    ({"foot_positions": np.zeros((240, 4))}, r"foot_positions.*\(240, 4, 3\)"),
    ({"phase": bad_phase()}, "phase.*increase"),
    ({"phase": np.arange(240) / 240 + 0.001}, "phase.*start at 0"),
    ({"root_height": with_nan("root_height")}, "root_height.*non-finite"),
    ({"joint_velocities": with_nan("joint_velocities")}, "joint_velocities.*non-finite"),
    ({"format_version": np.array(4)}, "format_version must be one of"),
    (
      {"format_version": np.array(3), "character": np.array("quadruped")},
      "version-3 clip .a stride family. needs 'stride_speeds'",
    ),
    ({"format_version": np.array(2)}, "version-2 clip needs the scalar .character."),
    ({"format_version": np.array(2), "character": np.array("robot")}, "registered character"),
    ({"period": np.array(-1.0)}, "period"),
    ({"period": np.array([0.48, 0.48])}, "period.*scalar"),
    ({"name": np.array("")}, "name"),
    ({"root_orientation": np.zeros((240, 4))}, "unit quaternions"),
    ({"foot_contacts": np.full((240, 4), 2)}, "foot_contacts.*booleans"),
    ({"speed_range": np.array([0.8, 0.9])}, r"speed_range must hold the mean speed 1\.000"),
    ({"speed_range": np.array([0.8, 1.2, 1.3])}, "speed_range must be two finite speeds"),
    ({"speed_range": np.array(["slow", "fast"])}, "speed_range.*two speeds"),
  ],
)
def test_malformed_clips_are_refused_naming_the_file(tmp_path, changes, message):
  path = write_clip(tmp_path / "bad.npz", **changes)
  with pytest.raises(ValueError, match=message) as error:
    clip.load_clip(path)
  assert str(path) in str(error.value)


def test_truncated_and_corrupt_files_are_refused(tmp_path):
  good = write_clip(tmp_path / "good.npz")
  data = good.read_bytes()
  truncated = tmp_path / "truncated.npz"
  truncated.write_bytes(data[: len(data) // 2])
  corrupt = tmp_path / "corrupt.npz"
  corrupt.write_bytes(data[:2000] + bytes(len(data) - 4000) + data[-2000:])
  garbage = tmp_path / "garbage.npz"
  garbage.write_bytes(b"not a clip at all")
  single = tmp_path / "single.npz"
  with open(single, "wb") as file:
    np.save(file, np.zeros(3))
  for path in (truncated, corrupt, garbage, single):
    with pytest.raises(ValueError, match="npz") as error:
      clip.load_clip(path)
    assert str(path) in str(error.value)
  with pytest.raises(FileNotFoundError):
    clip.load_clip(tmp_path / "absent.npz")


def test_failed_save_leaves_nothing_half_written(tmp_path, monkeypatch):
  path = tmp_path / "trot.npz"
  clip.save_clip(motions.get("stand"), path)
  before = path.read_bytes()

  def fail_halfway(file, **arrays):
    file.write(b"PK\x03\x04 half an archive")
    raise OSError("disk full")

  monkeypatch.setattr(clip.np, "savez_compressed", fail_halfway)
  with pytest.raises(OSError, match="disk full"):
    clip.save_clip(motions.get("trot"), path)
  assert os.listdir(tmp_path) == ["trot.npz"]
  assert path.read_bytes() == before  # the old clip is untouched
  with pytest.raises(TypeError):
    clip.save_clip("trot", tmp_path / "other.npz")


def test_motion_from_user_samples():
  # A hand-made two-sample cycle: the format is all a user needs.
  samples = {key: np.zeros((2,) + shape) for key, shape in motions.motion.FIELDS.items()}
  samples["phase"] = np.array([0.0, 0.5])
  samples["root_orientation"][:, 0] = 1.0
  samples["root_velocity"][:, 0] = [1.0, 3.0]
  samples["foot_contacts"] = np.ones((2, 4), dtype=bool)
  motion = motions.Motion("custom", 2.0, samples)
  assert motion.speed == pytest.approx(2.0)
  assert motion.root_position(0.5)[0] == pytest.approx(2.0)  # 1 s at a mean of 2 m/s
  with pytest.raises(ValueError, match="period"):
    motions.Motion("custom", 0.0, samples)
  assert library.num_samples("jump") == 480
