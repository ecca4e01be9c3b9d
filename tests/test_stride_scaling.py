"""Tests for stride-scaled motions: cycles whose stride grows with the speed directive."""

import dataclasses

import numpy as np
import pytest

from tmt_dmc import motions
from tmt_dmc.motions import clip, gait
from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig, rewards
from tmt_dmc.sim import env as batched_env
from tmt_dmc.templates import checkpoint

PHASES = np.arange(400) / 400
LOWER = np.tile([-0.863, -1.0, -2.818], 4)
UPPER = np.tile([0.863, 2.6, -0.888], 4)


def _cycle(name, speed, samples=96):
  params = dataclasses.replace(motions.parameters(name), speed=speed)
  return gait.Gait(params).motion(samples)


@pytest.fixture(scope="module")
def canter():
  return motions.get("canter")


@pytest.fixture(scope="module")
def small():
  # A small trot family, for exact checks of the blend.
  return motions.StrideScaledMotion([_cycle("trot", s) for s in (0.5, 1.0, 1.5)], 1.0)


def test_canter_strides_span_its_directive_range(canter):
  assert isinstance(canter, motions.StrideScaledMotion)
  low, high = batched_env.directive_range(canter)
  np.testing.assert_allclose(canter.speeds, [low[0], canter.speed, high[0]], atol=1e-9)
  assert motions.stride_speeds("trot") == ()
  assert not isinstance(motions.get("trot"), motions.StrideScaledMotion)


def test_without_a_speed_it_is_the_nominal_cycle(small):
  nominal = small.cycles[1]
  np.testing.assert_array_equal(small.joint_angles(PHASES), nominal.joint_angles(PHASES))
  np.testing.assert_array_equal(small.root_position(PHASES), nominal.root_position(PHASES))
  assert small.mean_speed() == pytest.approx(1.0)


def test_at_a_tabulated_speed_it_is_that_cycle(small):
  for cycle in small.cycles:
    speed = np.full(PHASES.shape, cycle.speed)
    np.testing.assert_allclose(small.joint_angles(PHASES, speed), cycle.joint_angles(PHASES))
    np.testing.assert_allclose(small.foot_positions(PHASES, speed), cycle.foot_positions(PHASES))
    state = small.state(PHASES, speed)
    np.testing.assert_allclose(state["root_velocity"], cycle.root_velocity(PHASES))


def test_between_speeds_it_blends_linearly_and_per_query(small):
  slow, nominal, fast = small.cycles
  mixed = np.where(np.arange(len(PHASES)) % 2 == 0, 0.75, 1.25)
  angles = small.joint_angles(PHASES, mixed)
  low = 0.5 * (slow.joint_angles(PHASES) + nominal.joint_angles(PHASES))
  high = 0.5 * (nominal.joint_angles(PHASES) + fast.joint_angles(PHASES))
  np.testing.assert_allclose(angles[::2], low[::2], atol=1e-9)
  np.testing.assert_allclose(angles[1::2], high[1::2], atol=1e-9)
  # A scalar speed broadcasts; the cycle's travel is the blended speed's stride.
  end = np.nextafter(1.0, 0.0)
  assert small.root_position(end, 1.25)[0] == pytest.approx(1.25 * small.period, rel=1e-6)
  np.testing.assert_allclose(small.mean_speed(np.array([0.75, 1.25])), [0.75, 1.25])


def test_outside_the_tabulated_speeds_it_holds_the_end_stride(small):
  np.testing.assert_allclose(small.joint_angles(PHASES, 3.0), small.cycles[-1].joint_angles(PHASES))
  np.testing.assert_allclose(small.joint_angles(PHASES, 0.0), small.cycles[0].joint_angles(PHASES))
  np.testing.assert_allclose(small.mean_speed(np.array([0.0, 3.0])), [0.5, 1.5])


def test_contacts_are_the_same_at_every_speed(small):
  np.testing.assert_array_equal(small.foot_contacts(PHASES, 1.5), small.foot_contacts(PHASES))


def _stance_slip(motion, speed):
  root_x = motion.root_position(PHASES, speed)[:, 0]
  feet_x = motion.foot_positions(PHASES, speed)[..., 0] + root_x[:, None]
  contacts = motion.foot_contacts(PHASES)
  worst = 0.0
  for leg in range(4):
    down = contacts[:, leg]
    steps = np.flatnonzero(down[1:] & down[:-1])
    if len(steps):
      worst = max(worst, float(np.max(np.abs(np.diff(feet_x[:, leg])[steps]))))
  return worst


@pytest.mark.parametrize("speed", [1.35, 1.6, 1.8, 2.0, 2.25])
def test_canter_feet_do_not_slide_at_any_speed_and_stay_in_range(canter, speed):
  # Blending two cycles whose stance feet stand still keeps them still: the world position
  # of a foot is the blend of two constants.
  assert _stance_slip(canter, speed) < 2e-3
  angles = canter.joint_angles(PHASES, speed)
  assert np.all(angles >= LOWER + 0.05) and np.all(angles <= UPPER - 0.05)


def test_faster_canter_takes_longer_strides(canter):
  # The hips swing further at the top of the range, not just faster.
  hips = slice(1, 12, 3)
  sweep = [np.ptp(canter.joint_angles(PHASES, s)[:, hips], axis=0).mean() for s in canter.speeds]
  assert sweep[0] < sweep[1] < sweep[2]


def test_bad_families_are_refused():
  trot = [_cycle("trot", s) for s in (0.5, 1.0)]
  with pytest.raises(ValueError, match="at least two cycles"):
    motions.StrideScaledMotion(trot[:1], 0.5)
  with pytest.raises(ValueError, match="no cycle at the nominal speed"):
    motions.StrideScaledMotion(trot, 0.8)
  with pytest.raises(ValueError, match="name and period"):
    motions.StrideScaledMotion([trot[0], _cycle("pace", 1.0)], 1.0)
  with pytest.raises(ValueError, match="same phases"):
    motions.StrideScaledMotion([trot[0], _cycle("trot", 1.0, samples=48)], 1.0)
  # Footfalls of their own, but another count of stances: nothing to blend them by.
  split = dict(trot[0].samples, foot_contacts=trot[0].samples["foot_contacts"].copy())
  first = int(np.flatnonzero(split["foot_contacts"][:, 0])[0])
  split["foot_contacts"][first + 5 : first + 8, 0] = False
  split = motions.Motion("trot", trot[0].period, split, speed_range=trot[0].speed_range)
  with pytest.raises(ValueError, match="as many stances per foot as the nominal one; foot 0"):
    motions.StrideScaledMotion([split, trot[1]], 1.0)


def _with_stances_shortened(cycle, samples):
  """`cycle` with each stance lifting off `samples` earlier (its own footfalls)."""
  contacts = cycle.samples["foot_contacts"].copy()
  for _ in range(samples):  # drop the last sample of each stance
    lifts = contacts & ~np.roll(contacts, -1, axis=0)
    contacts &= ~lifts
  arrays = dict(cycle.samples, foot_contacts=contacts)
  return motions.Motion(cycle.name, cycle.period, arrays, speed_range=cycle.speed_range)


def test_cycles_with_their_own_footfalls_blend_touchdown_and_lift_off(small, tmp_path):
  fast = _with_stances_shortened(small.cycles[2], 8)  # 8 of 96 samples shorter
  family = motions.StrideScaledMotion([small.cycles[0], small.cycles[1], fast], 1.0)
  assert small.shared_footfalls and not family.shared_footfalls
  fine = np.random.default_rng(0).random(5000)
  for cycle in family.cycles:  # at each tabulated speed, exactly that cycle's
    np.testing.assert_array_equal(
      family.foot_contacts(fine, cycle.speed), cycle.foot_contacts(fine)
    )
  np.testing.assert_array_equal(family.foot_contacts(fine), small.foot_contacts(fine))
  grid = np.arange(96000) / 96000  # duty to 1e-5
  duty = [family.foot_contacts(grid, s).mean() for s in (1.0, 1.25, 1.5)]
  np.testing.assert_allclose(duty, [duty[0], duty[0] - 4 / 96, duty[0] - 8 / 96], atol=1e-4)
  np.testing.assert_array_equal(
    family.state(PHASES, 1.25)["foot_contacts"], family.foot_contacts(PHASES, 1.25)
  )
  assert checkpoint.motion_hash(family) != checkpoint.motion_hash(small)
  motions.save_clip(family, tmp_path / "family.npz")
  loaded = clip.load_clip(tmp_path / "family.npz")
  assert not loaded.shared_footfalls
  assert checkpoint.motion_hash(loaded) == checkpoint.motion_hash(family)
  # The reward's contact term and the fidelity reference follow the directive's speed.
  down = family.foot_contacts(np.full(3, 0.3), np.array([1.0, 1.25, 1.5]))
  match = rewards.contact_match(family, np.full(3, 0.3), down, np.array([1.0, 1.25, 1.5]))
  np.testing.assert_array_equal(match, 1.0)


def test_motion_hash_tells_a_scaled_motion_from_its_nominal_cycle(canter):
  assert checkpoint.motion_hash(canter) != checkpoint.motion_hash(canter.cycles[1])


def test_reward_and_reset_follow_the_directive_stride(canter):
  env = BatchedQuadrupedEnv(
    num_worlds=3, motion="canter", config=EnvConfig(init_noise=0.0), num_threads=1, seed=0
  )
  try:
    env.init_other_motions = 0.0
    env.reset_worlds(np.arange(3), phase=0.3)
    speeds = env.directive[:, 0]
    joints = env.physics.qpos[:, env.index.joint_qpos]
    np.testing.assert_allclose(joints, canter.joint_angles(np.full(3, 0.3), speeds), atol=1e-9)
    # In its reference state at the top speed, the pose term is exact against the top
    # stride and not against the nominal one (on the generator's family: the recorded
    # canter turns a little within its cycle, which a no-turn directive does not ask for).
    canter = motions.builtin("canter", generate=True)
    directive = np.array([[2.25, 0.0]])
    qpos, qvel = batched_env.reference_qpos_qvel(
      canter, 0.3, 0.0, env.index, env.model.qpos0, env.model.nv, 2.25
    )
    args = (
      qpos[:, env.index.root_qpos],
      qvel[:, env.index.root_qvel],
      qpos[:, env.index.joint_qpos],
      qvel[:, env.index.joint_qvel],
    )
    own = rewards.imitation_terms(canter, np.array([0.3]), directive, *args)
    nominal = rewards.imitation_terms(canter.cycles[1], np.array([0.3]), directive, *args)
    assert own["pose"][0] == pytest.approx(1.0)
    assert own["directive"][0] == pytest.approx(1.0)
    assert nominal["pose"][0] < 0.99
  finally:
    env.close()
