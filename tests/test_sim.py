"""Tests for the batched engine and its TorchRL environment."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tmt_dmc import motions, tasks
from tmt_dmc.sim import BatchedPhysics, BatchedQuadrupedEnv, EnvConfig, observations, rewards
from tmt_dmc.sim import env as batched_env
from tmt_dmc.walkers.quadruped import FALL_TOUCH_SENSORS


@pytest.fixture(scope="module")
def env():
  environment = BatchedQuadrupedEnv(num_worlds=4, motion="trot", num_threads=2, seed=0)
  yield environment
  environment.close()


def _rollout(environment, seed, steps=10):
  environment.set_seed(seed)
  generator = torch.Generator().manual_seed(seed)
  td = environment.reset()
  observations_seen = [td["observation"].clone()]
  for _ in range(steps):
    td["action"] = torch.rand((environment.num_worlds, 12), generator=generator) * 2 - 1
    td = environment.step(td)["next"]
    observations_seen.append(td["observation"].clone())
  return torch.stack(observations_seen)


def test_check_env_specs(env):
  check_env_specs(env)


def test_rollout_shapes(env):
  td = env.rollout(5, break_when_any_done=False)
  assert td.batch_size == torch.Size([4, 5])
  assert td["next", "observation"].shape == (4, 5, observations.SIZE)
  assert td["next", "reward"].shape == (4, 5, 1)
  assert torch.isfinite(td["next", "observation"]).all()


def test_same_seed_same_rollout(env):
  first, second = _rollout(env, seed=3), _rollout(env, seed=3)
  torch.testing.assert_close(first, second, rtol=0, atol=0)
  assert not torch.equal(first, _rollout(env, seed=4))


def test_partial_reset_touches_only_masked_worlds(env):
  env.reset()
  td = env.rand_step(env.reset())
  before = env.get_state()
  mask = torch.tensor([True, False, True, False]).reshape(4, 1)
  reset_td = td["next"].clone()
  reset_td["_reset"] = mask
  env.reset(reset_td)
  after = env.get_state()
  np.testing.assert_array_equal(after[[1, 3]], before[[1, 3]])
  assert not np.allclose(after[[0, 2]], before[[0, 2]])
  assert np.all(env.episode_steps[[0, 2]] == 0) and np.all(env.episode_steps[[1, 3]] == 1)


def test_state_restore_is_exact(env):
  env.reset()
  actions = [torch.rand(4, 12) * 2 - 1 for _ in range(6)]
  state, phase, directive = env.get_state(), env.phase.copy(), env.directive.copy()

  def play():
    td = env.reset()
    env.set_state(state, phase=phase, directive=directive)
    for action in actions:
      td["action"] = action
      td = env.step(td)["next"]
    return env.get_state(), td["observation"]

  (state_a, obs_a), (state_b, obs_b) = play(), play()
  np.testing.assert_array_equal(state_a, state_b)
  torch.testing.assert_close(obs_a, obs_b, rtol=0, atol=0)


def test_state_keeps_actuator_activations():
  import mujoco

  xml = """<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size="0.1" mass="1"/>
  </body></worldbody><actuator><general joint="j" dyntype="filter" dynprm="0.1"/></actuator>
  </mujoco>"""
  model = mujoco.MjModel.from_xml_string(xml)
  physics = BatchedPhysics(model, num_worlds=2, substeps=5)
  physics.step(np.ones((2, 1)))
  assert np.all(physics.state[:, -model.na :] != 0.0)  # act sits at the state's end
  saved = physics.get_state()
  physics.step(np.ones((2, 1)))
  advanced = physics.get_state()
  physics.set_state(saved)
  physics.step(np.ones((2, 1)))
  np.testing.assert_array_equal(physics.get_state(), advanced)
  physics.close()


def test_push_changes_torso_velocity_by_push_dv():
  """In the air (nothing else acting horizontally) a push adds exactly push_dv."""
  environment = BatchedQuadrupedEnv(
    num_worlds=2,
    motion="stand",
    config=EnvConfig(push_dv=0.5, push_interval=0.25, push_duration=0.1),
    seed=0,
  )
  td = environment.reset()
  state = environment.get_state()
  state[:, 1 + environment.index.root_qpos.start + 2] = 20.0  # far above the floor
  state[:, 1 + environment.model.nq : 1 + environment.model.nq + environment.model.nv] = 0.0
  environment.set_state(state)
  speeds = []
  for _ in range(14):
    td["action"] = torch.zeros(2, 12)
    td = environment.step(td)["next"]
    velocity = environment.physics.qvel[:, environment.index.root_qvel][:, :2]
    speeds.append(np.linalg.norm(velocity, axis=-1))
  environment.close()
  speeds = np.stack(speeds)
  # The first push starts after step 9 and lasts 4 steps (0.1 s). Limbs swinging under
  # PD control move the torso a little relative to the centre of mass.
  assert speeds[:9].max() < 0.02
  np.testing.assert_allclose(speeds[13], 0.5, atol=0.05)


def test_divergence_resets_only_that_world(env):
  td = env.reset()
  state = env.get_state()
  exploded = state[1].copy()
  qvel = slice(1 + env.model.nq, 1 + env.model.nq + env.model.nv)
  exploded[qvel] = 1e6
  env.physics.state[1] = exploded  # what a blow-up leaves behind, bypassing validation
  count = env.divergence_count
  td["action"] = torch.zeros(4, 12)
  out = env.step(td)["next"]
  assert env.divergence_count == count + 1
  assert out["truncated"][1].item() and not out["truncated"][[0, 2, 3]].any()
  assert np.all(np.isfinite(env.get_state()))
  assert env.episode_steps[1] == 0


def test_bad_input_is_a_clear_error():
  with pytest.raises(ValueError, match="num_worlds"):
    BatchedQuadrupedEnv(num_worlds=0)
  with pytest.raises(ValueError, match="trot"):
    BatchedQuadrupedEnv(num_worlds=1, motion="gallop")


def test_wrong_state_size_is_a_clear_error(env):
  with pytest.raises(ValueError, match="state"):
    env.set_state(np.zeros(env.state_size - 1))


def test_fall_terminates():
  environment = BatchedQuadrupedEnv(num_worlds=2, motion="trot", seed=0)
  td = environment.reset()
  state = environment.get_state()
  # Upside down, a little above the ground: the torso lands on its back.
  qpos = slice(1, 1 + environment.model.nq)
  flipped = state[:, qpos].copy()
  flipped[:, environment.index.root_qpos.start + 2] = 0.2
  flipped[:, environment.index.root_qpos.start + 3 : environment.index.root_qpos.stop] = [
    0,
    1,
    0,
    0,
  ]
  state[:, qpos] = flipped
  environment.set_state(state)
  terminated = False
  torso_touched = np.zeros(2, dtype=bool)
  for _ in range(20):
    td["action"] = torch.zeros(2, 12)
    td = environment.step(td)["next"]
    terminated = terminated or bool(td["terminated"].all())
    # What touched is recorded per step: on its back, the torso, and never a foot.
    assert environment.fall_touches.shape == (2, len(FALL_TOUCH_SENSORS))
    torso_touched |= environment.fall_touches[:, FALL_TOUCH_SENSORS.index("torso_touch")]
  assert terminated and torso_touched.all()
  environment.close()


def test_batched_and_composer_observe_the_same(env):
  """One model, two runners: the same physics state gives the same observations."""
  composer_env = tasks.load("imitation_trot", random_state=1)
  composer_env.reset()
  task, physics = composer_env.task, composer_env.physics
  for _ in range(3):
    composer_env.step(np.zeros(12) + 0.1)
  env.reset()
  # The Composer arena compiles to the same model; carry its state over to world 2.
  state = np.concatenate(
    [[physics.data.time], physics.data.qpos, physics.data.qvel, physics.data.act]
  )
  full = env.get_state()[2].copy()
  full[: len(state)] = state
  env.set_state(full, worlds=[2], phase=task.phase)
  env.directive[2] = task.directive
  env.previous_action[2] = task.walker.prev_action
  physics.forward()
  ours = env._observation()[2]
  theirs = task._observation(physics)
  np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6)
  # ... and the pieces equal dm_control's own walker observables.
  walker = task.walker
  obs = walker.observables
  slices = observations.SLICES
  np.testing.assert_allclose(ours[slices["joint_angles"]], obs.joints_pos(physics), atol=1e-6)
  np.testing.assert_allclose(ours[slices["joint_velocities"]], obs.joints_vel(physics), atol=1e-5)
  np.testing.assert_allclose(ours[slices["torso_height"]], [obs.body_height(physics)], atol=1e-6)
  np.testing.assert_allclose(-ours[slices["gravity"]], obs.world_zaxis(physics), atol=1e-6)
  np.testing.assert_allclose(
    ours[slices["torso_velocity"]], obs.sensors_velocimeter(physics), atol=1e-5
  )
  np.testing.assert_allclose(
    ours[slices["torso_angular_velocity"]], obs.sensors_gyro(physics), atol=1e-5
  )
  np.testing.assert_allclose(ours[slices["foot_contacts"]], obs.foot_contacts(physics), atol=0)
  # The reward of the two runners agrees too.
  np.testing.assert_allclose(rewards.imitation_reward(env)[2], task.get_reward(physics), rtol=1e-6)
  composer_env.close()


def test_runners_step_the_same_physics(env):
  """A control period stepped by both runners from one state ends in the same state."""
  composer_env = tasks.load("imitation_trot", random_state=2)
  composer_env.reset()
  task, physics = composer_env.task, composer_env.physics
  td = env.reset()
  start = np.concatenate([[physics.data.time], physics.data.qpos, physics.data.qvel])
  full = env.get_state()[0].copy()
  full[: len(start)] = start
  env.set_state(full, worlds=[0], phase=task.phase)
  composer_env.step(np.zeros(12))  # both runners act on the reference at the same phase
  td["action"] = torch.zeros(4, 12)
  env.step(td)
  np.testing.assert_allclose(env.physics.qpos[0], physics.data.qpos, atol=1e-5)
  np.testing.assert_allclose(env.physics.qvel[0], physics.data.qvel, atol=1e-3)
  composer_env.close()


def test_directive_range_is_zero_for_stationary_motions():
  low, high = batched_env.directive_range(motions.get("stand"))
  assert np.all(low == 0) and np.all(high == 0)


def test_contact_match_counts_feet_that_agree_with_the_reference():
  jump = batched_env.motions.get("jump")
  phase = np.linspace(0.0, 1.0, 50, endpoint=False)
  own = jump.foot_contacts(phase)
  np.testing.assert_array_equal(rewards.contact_match(jump, phase, own), 1.0)
  np.testing.assert_array_equal(rewards.contact_match(jump, phase, ~own), 0.0)
  one_wrong = own.copy()
  one_wrong[:, 2] = ~one_wrong[:, 2]
  np.testing.assert_array_equal(rewards.contact_match(jump, phase, one_wrong), 0.75)


def test_contact_weight_blends_the_contact_match_into_the_reward():
  rewards_by_weight = {}
  for weight in (0.0, 0.5):
    environment = BatchedQuadrupedEnv(
      num_worlds=6, motion="jump", config=EnvConfig(contact_weight=weight), num_threads=1, seed=0
    )
    td = environment.reset()
    seen = []
    for _ in range(12):
      td["action"] = torch.zeros((6, 12))
      td = environment.step(td)["next"]
      seen.append(td["reward"].squeeze(-1).numpy().copy())
    environment.close()
    rewards_by_weight[weight] = np.array(seen)
  # Same seed, same actions, same physics: the difference is the contact share alone,
  # half of a quarter-step fraction of the four feet.
  match = (rewards_by_weight[0.5] - 0.5 * rewards_by_weight[0.0]) / 0.5
  np.testing.assert_allclose(match * 4, np.round(match * 4), atol=1e-5)  # float32 rewards
  assert match.min() >= 0.0 and match.max() <= 1.0
  assert 0.0 < match.mean() < 1.0
  with pytest.raises(ValueError, match="contact_weight"):
    BatchedQuadrupedEnv(num_worlds=1, config=EnvConfig(contact_weight=1.5))


def mixes_a_cycle_mean_term(field, scale, motion, offset_of, turns=None):
  """Steps an env with `field`=0.5 beside a plain one, on the same actions: each reward is
  half the plain one and half exp(-k e^2), e the mean over the last cycle (the steps since
  the reset, when fewer) of `offset_of(env)`. turns: the worlds' asked turning rates.
  Returns the env, still open."""
  environment = BatchedQuadrupedEnv(
    num_worlds=4, motion=motion, config=EnvConfig(**{field: 0.5}), num_threads=1, seed=0
  )
  plain = BatchedQuadrupedEnv(num_worlds=4, motion=motion, num_threads=1, seed=0)
  cycle = environment._cycle_steps
  assert cycle == round(environment.motion.period / environment.control_timestep)
  td, plain_td = environment.reset(), plain.reset()
  if turns is not None:
    environment.directive[:, 1] = plain.directive[:, 1] = turns
  offsets = []
  for step in range(cycle + 5):
    action = 0.3 * torch.ones((4, 12)) * np.sin(step)
    td["action"], plain_td["action"] = action, action.clone()
    td, plain_td = environment.step(td)["next"], plain.step(plain_td)["next"]
    offsets.append(offset_of(environment))
    mean = np.mean(offsets[-cycle:], axis=0)
    term = np.exp(-rewards.SCALES[scale] * mean**2)
    alive = ~td["terminated"].squeeze(-1).numpy()
    expected = 0.5 * plain_td["reward"].squeeze(-1).numpy() + 0.5 * term
    np.testing.assert_allclose(td["reward"].squeeze(-1).numpy()[alive], expected[alive], atol=1e-5)
  plain.close()
  return environment


def root_of(environment):
  index = environment.index
  qpos, qvel = environment.physics.qpos, environment.physics.qvel
  return qpos[:, index.root_qpos][:, 3:7], qvel[:, index.root_qvel]


def test_cycle_speed_weight_rewards_the_speed_averaged_over_the_last_cycle():
  def speed_offset(environment):
    target = rewards.target_forward_speed(
      environment.motion, environment.phase, environment.directive
    )
    return observations.forward_speed(*root_of(environment)) - target

  environment = mixes_a_cycle_mean_term("cycle_speed_weight", "cycle_speed", "canter", speed_offset)
  # A steady 0.1 m/s shortfall costs a fifth of the term; the per-step directive term
  # keeps 0.98 of its value for it.
  assert np.exp(-rewards.SCALES["cycle_speed"] * 0.01) < 0.8
  environment.reset_worlds([0])
  assert not environment._speed_offsets[0].any() and environment._speed_offsets[1].any()
  environment.close()
  with pytest.raises(ValueError, match="cycle_speed_weight"):
    BatchedQuadrupedEnv(num_worlds=1, config=EnvConfig(cycle_speed_weight=-0.1))


def test_cycle_turn_weight_rewards_the_turning_rate_averaged_over_the_last_cycle():
  def turn_offset(environment):
    return rewards.yaw_rate(*root_of(environment)) - environment.directive[:, 1]

  # Worlds asked to turn either way, and not at all.
  environment = mixes_a_cycle_mean_term(
    "cycle_turn_weight", "cycle_turn", "trot", turn_offset, turns=[0.5, -0.5, 0.0, 0.25]
  )
  # A dog going straight when asked 0.5 rad/s keeps little of the term; the per-step
  # directive term keeps 0.88 of its value for it.
  assert np.exp(-rewards.SCALES["cycle_turn"] * 0.25) < 0.01
  assert np.exp(-rewards.SCALES["directive"] * 0.25 * 0.25) > 0.88
  environment.reset_worlds([0])
  assert not environment._turn_offsets[0].any() and environment._turn_offsets[1].any()
  environment.close()
  with pytest.raises(ValueError, match="cycle_turn_weight"):
    BatchedQuadrupedEnv(num_worlds=1, config=EnvConfig(cycle_turn_weight=1.5))


def test_stance_slip_term_scores_the_stance_feet_horizontal_speed():
  previous = np.zeros((3, 4, 3))
  feet = previous.copy()
  feet[1, 0, 0] = 0.0025  # 2.5 mm in a 25 ms step: 0.1 m/s
  feet[2, :, 2] = 0.05  # lifted, not slid
  stance = np.ones((3, 4), dtype=bool)
  term = rewards.stance_slip_term(previous, feet, stance, 0.025)
  np.testing.assert_allclose(term, [1.0, np.exp(-rewards.SCALES["slip"] * 0.01 / 4), 1.0])
  # A sliding foot out of stance costs nothing; no foot down scores 1.
  stance[1, 0] = False
  np.testing.assert_allclose(rewards.stance_slip_term(previous, feet, stance, 0.025)[1], 1.0)
  none = np.zeros((3, 4), dtype=bool)
  np.testing.assert_allclose(rewards.stance_slip_term(previous, feet, none, 0.025), 1.0)


def test_slip_weight_blends_the_stance_slip_into_the_reward():
  """Same seed and actions: the difference is the slip share alone, a term in [0, 1] that a
  reset does not charge for the jump from the old feet to the new."""
  seen = {}
  for weight in (0.0, 0.4):
    environment = BatchedQuadrupedEnv(
      num_worlds=4, motion="trot", config=EnvConfig(slip_weight=weight), num_threads=1, seed=0
    )
    td = environment.reset()
    steps = []
    for step in range(16):
      if step == 8:
        environment.reset_worlds([0])
      td["action"] = torch.zeros((4, 12))
      td = environment.step(td)["next"]
      steps.append(td["reward"].squeeze(-1).numpy().copy())
    seen[weight] = np.array(steps)
    if weight:
      feet = environment._world_feet()
      np.testing.assert_allclose(environment._previous_feet, feet)
    environment.close()
  term = (seen[0.4] - 0.6 * seen[0.0]) / 0.4
  assert term.min() >= -1e-5 and term.max() <= 1.0 + 1e-5
  assert 0.0 < term.mean() < 1.0
  assert term[8, 0] > 0.5  # the reset's step: the new feet against the reset's, not the old
  with pytest.raises(ValueError, match="slip_weight"):
    BatchedQuadrupedEnv(num_worlds=1, config=EnvConfig(slip_weight=2.0))


def test_smooth_weight_scores_the_change_of_the_actions_between_steps():
  """Same seed and actions: the difference is the smoothness share alone, exp(-25 c^2) of the
  actions' mean squared change, counted from a zero action after a reset."""
  seen = {}
  actions = [0.2 * (-1.0) ** step * torch.ones((3, 12)) for step in range(6)]
  actions[3] = actions[2].clone()  # two steps without a change
  for weight in (0.0, 0.5):
    environment = BatchedQuadrupedEnv(
      num_worlds=3, motion="trot", config=EnvConfig(smooth_weight=weight), num_threads=1, seed=0
    )
    td = environment.reset()
    steps = []
    for step, action in enumerate(actions):
      if step == 4:
        environment.reset_worlds([1])
      td["action"] = action
      td = environment.step(td)["next"]
      steps.append(td["reward"].squeeze(-1).numpy().copy())
    seen[weight] = np.array(steps, dtype=np.float64)
    environment.close()
  term = (seen[0.5] - 0.5 * seen[0.0]) / 0.5
  flip, first = np.exp(-25.0 * 0.4**2), np.exp(-25.0 * 0.2**2)
  np.testing.assert_allclose(term[0], first, atol=1e-5)  # from the reset's zero action
  np.testing.assert_allclose(term[1:3], flip, atol=1e-5)
  np.testing.assert_allclose(term[3], 1.0, atol=1e-5)
  np.testing.assert_allclose(term[4], [1.0, first, 1.0], atol=1e-5)  # world 1 was reset
  np.testing.assert_allclose(term[5], flip, atol=1e-5)
  with pytest.raises(ValueError, match="smooth_weight"):
    BatchedQuadrupedEnv(num_worlds=1, config=EnvConfig(smooth_weight=-0.1))


def test_cycle_speed_grace_leaves_the_first_cycles_after_a_reset_unscored():
  def rewards_of(**kwargs):
    environment = BatchedQuadrupedEnv(
      num_worlds=3, motion="jump", config=EnvConfig(**kwargs), num_threads=1, seed=0
    )
    td, seen = environment.reset(), []
    for _ in range(3 * environment._cycle_steps):
      td["action"] = torch.zeros((3, 12))
      td = environment.step(td)["next"]
      seen.append(td["reward"].squeeze(-1).numpy().copy())
    steps = environment._cycle_steps
    environment.close()
    return np.array(seen), steps

  plain, steps = rewards_of()
  scored, _ = rewards_of(cycle_speed_weight=0.5)
  graced, _ = rewards_of(cycle_speed_weight=0.5, cycle_speed_grace=2.0)
  # Within the grace the reward is the plain one; after it, the scored one.
  np.testing.assert_allclose(graced[: 2 * steps], plain[: 2 * steps], atol=1e-6)
  np.testing.assert_allclose(graced[2 * steps :], scored[2 * steps :], atol=1e-6)
  assert not np.allclose(scored[: 2 * steps], plain[: 2 * steps])
  with pytest.raises(ValueError, match="cycle_speed_grace"):
    BatchedQuadrupedEnv(
      num_worlds=1, config=EnvConfig(cycle_speed_weight=0.2, cycle_speed_grace=-1.0)
    )


def test_init_other_speeds_starts_other_motions_at_speeds_across_their_range():
  for init_other_speeds in (False, True):
    environment = BatchedQuadrupedEnv(
      num_worlds=64,
      motion="jump",
      config=EnvConfig(init_other_motions=1.0, init_other_speeds=init_other_speeds),
      num_threads=1,
      seed=3,
    )
    calls, original = [], environment._reference_state

    def recording(phase, yaw, motion=None, speed=None, calls=calls, original=original):
      calls.append((motion, speed))
      return original(phase, yaw, motion, speed)

    environment._reference_state = recording
    environment.reset()
    environment.close()
    others = [(motion, speed) for motion, speed in calls if motion is not None]
    assert others, "every world should start in another motion"
    for motion, speed in others:
      if not init_other_speeds:
        assert speed is None  # the nominal stride
        continue
      low, high = batched_env.directive_range(motion)
      assert np.all((low[0] <= speed) & (speed <= high[0]))
      if motion.name == "canter" and len(speed) > 3:
        assert np.ptp(speed) > 0.3  # spread over 1.35-2.25 m/s, not one stride


def _reference_rows(motion, count, seed=0):
  """qpos|qvel rows of `motion`'s reference, placed away from the origin."""
  model = batched_env.build_model()[0].model
  probe = BatchedQuadrupedEnv(num_worlds=1, motion=motion, num_threads=1)
  rng = np.random.default_rng(seed)
  qpos, qvel = batched_env.reference_qpos_qvel(
    probe.motion,
    rng.random(count),
    rng.uniform(-3, 3, count),
    probe.index,
    model.qpos0,
    model.nv,
  )
  probe.close()
  qpos[:, 0:2] = rng.uniform(-20, 20, (count, 2))
  return np.concatenate([qpos, qvel], axis=1)


def test_init_from_states_starts_worlds_in_the_given_states_at_the_origin():
  rows = _reference_rows("sit", 5)
  environment = BatchedQuadrupedEnv(
    num_worlds=64,
    motion="trot",
    config=EnvConfig(init_from_states=0.5),
    num_threads=1,
    seed=1,
    init_states=rows,
  )
  environment.reset()
  nq = environment.model.nq
  qpos, qvel = environment.physics.qpos.copy(), environment.physics.qvel.copy()
  environment.close()
  np.testing.assert_allclose(qpos[:, 0:2], 0.0, atol=1e-12)  # moved to the origin
  given = np.zeros(64, dtype=bool)
  for row in rows:
    same = np.all(np.isclose(qpos[:, 2:], row[2:nq]), axis=1)
    np.testing.assert_allclose(qvel[same], np.broadcast_to(row[nq:], qvel[same].shape))
    given |= same
  # About half from the rows (a binomial draw), the rest at trot's own reference.
  assert 16 <= given.sum() <= 48
  trot_phase_heights = qpos[~given, 2]
  assert np.all(trot_phase_heights > 0.2)


def test_init_from_states_bad_input_is_a_clear_error():
  rows = _reference_rows("stand", 2)
  with pytest.raises(ValueError, match="needs init_states"):
    BatchedQuadrupedEnv(num_worlds=2, config=EnvConfig(init_from_states=0.3), num_threads=1)
  with pytest.raises(ValueError, match=r"fraction in \[0, 1\]"):
    BatchedQuadrupedEnv(
      num_worlds=2, config=EnvConfig(init_from_states=1.5), num_threads=1, init_states=rows
    )
  with pytest.raises(ValueError, match="at most 1"):
    BatchedQuadrupedEnv(
      num_worlds=2,
      config=EnvConfig(init_from_states=0.6, init_other_motions=0.6),
      num_threads=1,
      init_states=rows,
    )
  with pytest.raises(ValueError, match=r"\(K, nq \+ nv\)"):
    BatchedQuadrupedEnv(
      num_worlds=2, config=EnvConfig(init_from_states=0.3), num_threads=1, init_states=rows[:, :-1]
    )


def test_directive_edges_draws_speeds_from_the_ends_of_the_range():
  low, high = batched_env.directive_range(motions.get("jump"))
  tenth = 0.1 * (high[0] - low[0])
  shares = []
  for edges in (0.0, 0.5):
    environment = BatchedQuadrupedEnv(
      num_worlds=400, motion="jump", config=EnvConfig(directive_edges=edges), num_threads=1, seed=2
    )
    environment.reset()
    speed = environment.directive[:, 0].copy()
    environment.close()
    assert np.all((low[0] <= speed) & (speed <= high[0]))
    shares.append(np.mean((speed < low[0] + tenth) | (speed > high[0] - tenth)))
  # Uniform: the outer tenths hold a fifth; half the episodes there: 0.5 + 0.5 x 0.2.
  assert abs(shares[0] - 0.2) < 0.06
  assert abs(shares[1] - 0.6) < 0.08
  with pytest.raises(ValueError, match="directive_edges"):
    BatchedQuadrupedEnv(num_worlds=2, config=EnvConfig(directive_edges=-0.1), num_threads=1)
