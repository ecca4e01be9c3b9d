"""Reference inverse dynamics (`tmt_dmc.sim.dynamics`)."""

import numpy as np
import pytest

from tmt_dmc import motions
from tmt_dmc.motions import dynamics


@pytest.fixture(scope="module")
def stand():
  return dynamics.reference_dynamics(motions.get("stand"), samples=8)


def test_standing_is_held_by_the_four_feet_within_the_friction_cone(stand):
  np.testing.assert_allclose(stand.residual_force, 0.0, atol=1e-3 * stand.weight)
  np.testing.assert_allclose(stand.residual_moment, 0.0, atol=1e-2)
  # The feet carry the weight, each inside its friction pyramid.
  np.testing.assert_allclose(
    stand.ground_force[..., 2].sum(axis=1), stand.weight, rtol=1e-2
  )  # the stance sways a little
  assert (stand.ground_force[..., 2] > 0.0).all()
  tangential = np.abs(stand.ground_force[..., :2]).max(axis=-1)
  assert (tangential <= 1.0 * stand.ground_force[..., 2] + 1e-9).all()
  assert (stand.torque_ratio < 1.0).all()
  assert stand.summary()["infeasible_fraction"] == 0.0
  by_support = stand.summary()["by_support"]
  assert list(by_support) == [4] and by_support[4]["fraction"] == 1.0
  assert by_support[4]["residual_force_per_weight"] < 1e-3


def test_a_stance_with_no_foot_down_leaves_the_weight_unsupported():
  stand = motions.get("stand")
  samples = dict(stand.samples)
  samples["foot_contacts"] = np.zeros_like(samples["foot_contacts"])
  floating = motions.Motion("floating_stand", stand.period, samples)
  result = dynamics.reference_dynamics(floating, samples=8)
  np.testing.assert_allclose(result.residual_force, result.weight, rtol=1e-2)
  summary = result.summary()
  assert summary["infeasible_fraction"] == 1.0
  assert summary["infeasible_phases"] == [[0.0, 1.0]]
  assert summary["stance_residual_force_per_weight"] is None
  assert summary["flight_residual_force_per_weight"]["mean"] == pytest.approx(1.0, rel=1e-2)
  assert list(summary["by_support"]) == [0]
  assert summary["by_support"][0]["residual_force_per_weight"] == pytest.approx(1.0, rel=1e-2)


def test_runs_name_the_phase_intervals():
  phase = np.arange(10) / 10
  flags = np.array([0, 1, 1, 0, 0, 0, 1, 1, 1, 1], dtype=bool)
  assert dynamics._runs(phase, flags) == [[0.1, 0.3], [0.6, 1.0]]


def test_bad_input_is_a_clear_error():
  with pytest.raises(TypeError, match="Motion"):
    dynamics.reference_dynamics("stand")
  with pytest.raises(ValueError, match="samples"):
    dynamics.reference_dynamics(motions.get("stand"), samples=2)


def test_samples_next_to_a_contact_change_are_left_out_of_the_summary():
  jump = motions.get("jump")
  result = dynamics.reference_dynamics(jump, samples=40)
  changes = np.any(result.stance != np.roll(result.stance, 1, axis=0), axis=-1)
  assert changes.sum() >= 2  # a touchdown and a lift-off
  left_out = result.at_contact_change
  assert left_out[changes].all() and left_out.sum() <= 3 * changes.sum()
  assert not result.infeasible()[left_out].any()
  by_support = result.summary()["by_support"]
  assert list(by_support) == [0, 4]  # the flight and the four-footed stance
  total = sum(figures["fraction"] for figures in by_support.values())
  assert total == pytest.approx(1.0 - left_out.mean())


def test_a_box_sole_pushes_through_its_corners_on_the_ground():
  """The biped's flat soles push anywhere under them (its stand is held with no residual,
  whose sole centres alone left 0.03 of the weight); a heel strike only through the heel."""
  import mujoco

  from tmt_dmc import characters
  from tmt_dmc.sim.env import reference_qpos_qvel
  from tmt_dmc.sim.physics import ModelIndex, build_model

  biped = characters.get("biped")
  stand = dynamics.reference_dynamics(motions.get("biped_stand"), samples=4)
  np.testing.assert_allclose(stand.residual_force, 0.0, atol=1e-3 * stand.weight)
  np.testing.assert_allclose(stand.residual_moment, 0.0, atol=1e-2)
  physics, walker, _ = build_model(character=biped)
  model = physics.model.ptr
  data = mujoco.MjData(model)
  index = ModelIndex.from_physics(physics, walker, biped)
  left = model.geom(f"{walker.mjcf_model.model}/{biped.foot_geoms[0]}").id
  counts = []
  for phase in (0.0, 0.3):  # the walk's left heel strike, then its flat mid-stance
    qpos, _ = reference_qpos_qvel(
      motions.get("biped_walk"), phase, 0.0, index, model.qpos0, model.nv
    )
    data.qpos[:] = qpos[0]
    mujoco.mj_kinematics(model, data)
    points = dynamics._contact_points(model, data, left)
    counts.append(len(points))
    assert max(p[2] for p in points) - min(p[2] for p in points) <= dynamics.SOLE_TOLERANCE_M
  assert counts == [2, 4]


def test_a_balanced_canter_flies_its_centre_of_mass_on_the_ballistic_arc():
  """`balance_com`: the torso moves against the swinging legs, so that in the suspension the
  whole body's centre of mass, not the torso, follows the ballistic arc the air allows."""
  import dataclasses

  from tmt_dmc.motions import gait, library

  canter = library.parameters("canter")
  planned = gait.Gait(canter)
  balanced = gait.Gait(dataclasses.replace(canter, balance_com=True))
  flight = {}
  for name, cycle in (("planned", planned), ("balanced", balanced)):
    result = dynamics.reference_dynamics(cycle.motion(), samples=60)
    flight[name] = result.summary()["flight_residual_force_per_weight"]["mean"]
  assert flight["planned"] > 0.1  # the legs' swing asks the air for a tenth of the weight
  assert flight["balanced"] < 0.01
  # The feet keep the footfalls, and the correction is a centimetre, not a new gait.
  phase = np.linspace(0.0, 1.0, 50, endpoint=False)
  np.testing.assert_array_equal(balanced.foot_contacts(phase), planned.foot_contacts(phase))
  shift = balanced.root_position(phase) - planned.root_position(phase)
  assert 1e-3 < np.abs(shift).max() < 0.02


def test_a_pitch_balanced_jump_keeps_its_angular_momentum_through_the_flight():
  """`balance_pitch`: the torso turns against the swinging legs, so that in the air the whole
  body's angular momentum stays constant, as no moment can act on it there."""
  import dataclasses

  from tmt_dmc.motions import gait, library

  jump = library.parameters("jump")
  planned = gait.Gait(jump)
  balanced = gait.Gait(
    dataclasses.replace(jump, balance_com=True, balance_pitch=True), balance_samples=150
  )
  moment = {}
  for name, cycle in (("planned", planned), ("balanced", balanced)):
    result = dynamics.reference_dynamics(cycle.motion(), samples=60)
    moment[name] = result.summary()["flight_residual_moment_nm"]["mean"]
    np.testing.assert_allclose(
      np.linalg.norm(result.residual_moment_axes, axis=-1), result.residual_moment
    )
    if name == "planned":  # the jump's legs swing in pairs: the moment is all pitch
      axes = result.summary()["flight_residual_moment_by_axis_nm"]
      assert axes["pitch"] > 3.0 and axes["roll"] < 0.05 and axes["yaw"] < 0.05
  assert moment["planned"] > 3.0  # N m: the legs' swing asks the air to turn the body
  assert moment["balanced"] < 0.1 * moment["planned"]
  # The footfalls stay, the flight lands at the planned pitch, the turn is a few degrees.
  phase = np.linspace(0.0, 1.0, 300, endpoint=False)
  np.testing.assert_array_equal(balanced.foot_contacts(phase), planned.foot_contacts(phase))
  turn = np.degrees(balanced.root_pitch(phase) - planned.root_pitch(phase))
  assert 1.0 < np.abs(turn).max() < 10.0
  stance = planned.foot_contacts(phase).any(axis=-1)
  landing = np.flatnonzero(stance & ~np.roll(stance, 1))
  np.testing.assert_allclose(turn[landing], 0.0, atol=0.3)


def test_a_cycle_without_a_flight_gets_no_pitch_correction():
  import dataclasses

  from tmt_dmc.motions import gait, library

  trot = library.parameters("trot")
  balanced = gait.Gait(dataclasses.replace(trot, balance_pitch=True))
  phase = np.linspace(0.0, 1.0, 50, endpoint=False)
  np.testing.assert_array_equal(balanced.root_pitch(phase), gait.Gait(trot).root_pitch(phase))


def test_a_pitch_balanced_biped_jog_keeps_its_angular_momentum_through_the_flight():
  """The biped's pelvis turns against the legs too: its heavy legs keep their feet's paths
  in the world, so the fit takes more rounds, and the flight's pitch moment all but goes
  (roll and yaw, the legs' and arms' asymmetric swing, are not the pitch balance's)."""
  import dataclasses

  from tmt_dmc.motions import biped_gait

  # Lowered 4 cm and its swing's lift earlier: the built-in jog's legs, nearly straight,
  # cannot reach the footholds of a turned pelvis.
  jog = dataclasses.replace(biped_gait.parameters("biped_jog"), pelvis_height=0.84, swing_peak=0.3)
  planned = biped_gait.BipedGait(jog, balance_samples=150)
  balanced = biped_gait.BipedGait(dataclasses.replace(jog, balance_pitch=True), balance_samples=150)
  pitch = {}
  for name, cycle in (("planned", planned), ("balanced", balanced)):
    result = dynamics.reference_dynamics(cycle.motion(120), samples=60)
    pitch[name] = result.summary()["flight_residual_moment_by_axis_nm"]["pitch"]
  assert pitch["planned"] > 50.0  # N m
  assert pitch["balanced"] < 0.15 * pitch["planned"]
  phase = np.linspace(0.0, 1.0, 300, endpoint=False)
  np.testing.assert_array_equal(balanced.foot_contacts(phase), planned.foot_contacts(phase))
  turn = np.degrees(balanced.pelvis_pitch(phase) - planned.pelvis_pitch(phase))
  assert 1.0 < np.abs(turn).max() < 15.0


def test_a_jog_balanced_through_its_stance_and_braking_asks_less_of_knee_and_ground():
  """`balance_pitch_in_stance`: with the momentum held through the stance as well, the
  ground's force on the foot points at the centre of mass instead of far behind the knee,
  and the knee's stance torque falls below its limit (with the flight's balance alone the
  legs' swing asks the stance foot for the moment, and the knee for 1.7 times its limit).
  `stance_braking`: a force pointing at the centre of mass brakes it, then pushes it on;
  a path that does so leaves less force unsupplied than one at constant speed."""
  import dataclasses

  from tmt_dmc.motions import biped_gait

  jog = dataclasses.replace(
    biped_gait.parameters("biped_jog"),
    period=0.7,
    pelvis_height=0.84,
    toe_off_rate=2.0,
    foothold_offset=0.0,
    flat_end=0.65,
    balance_pitch=True,
  )
  summaries = {}
  for name, changes in (
    ("flight", {}),
    ("cycle", {"balance_pitch_in_stance": True}),
    ("braking", {"balance_pitch_in_stance": True, "stance_braking": True}),
  ):
    cycle = biped_gait.BipedGait(dataclasses.replace(jog, **changes), balance_samples=120)
    summaries[name] = dynamics.reference_dynamics(cycle.motion(120), samples=60).summary()
  knee = {name: s["peak_torque_ratio"]["knee"] for name, s in summaries.items()}
  residual = {name: s["stance_residual_force_per_weight"]["mean"] for name, s in summaries.items()}
  assert knee["flight"] > 1.3 and knee["cycle"] < 1.0 and knee["braking"] < 1.0, knee
  assert residual["braking"] < 0.5 * residual["cycle"], residual
  with pytest.raises(ValueError, match="balance_pitch_in_stance needs balance_pitch"):
    dataclasses.replace(jog, balance_pitch=False, balance_pitch_in_stance=True)


def test_stance_braking_keeps_the_mean_speed_and_the_footholds():
  """The braked path is slowest over the foot, fastest in the air, on the constant-speed
  path at each mid-stance (where the footholds are placed) and a stride ahead a cycle on."""
  import dataclasses

  from tmt_dmc.motions import biped_gait

  jog = dataclasses.replace(biped_gait.parameters("biped_jog"), balance_com=False)
  plain = biped_gait.BipedGait(jog)
  braked = biped_gait.BipedGait(dataclasses.replace(jog, stance_braking=True))
  phase = np.linspace(0.0, 1.0, 400, endpoint=False)
  forward = braked._rate(lambda q: braked.pelvis_position(q)[..., 0], phase)
  middle = 0.5 * jog.duty
  slowest = np.interp(middle, phase, forward)
  assert slowest < 0.97 * jog.speed and forward.max() > 1.02 * jog.speed
  assert forward.argmin() == np.abs(phase - middle).argmin()
  np.testing.assert_allclose(braked.braking_offset([middle, middle + 0.5]), 0.0, atol=1e-4)
  step = braked.pelvis_position(np.array([0.3, 1.3]))[:, 0]
  np.testing.assert_allclose(step[1] - step[0], jog.speed * jog.period, rtol=1e-9)
  stance = plain.foot_contacts(phase)
  world, plain_world = braked.foot_poses_world(phase)[0], plain.foot_poses_world(phase)[0]
  np.testing.assert_allclose(world[stance], plain_world[stance], atol=1e-12)
  with pytest.raises(ValueError, match="stance_braking needs a flight"):
    dataclasses.replace(biped_gait.parameters("biped_walk"), stance_braking=True)
