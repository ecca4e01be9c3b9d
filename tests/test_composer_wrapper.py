"""Tests for ComposerEnvWrapper: TorchRL over a dm_control Composer environment."""

import numpy as np
import pytest
import torch
from dm_control import composer
from dm_control.locomotion.arenas import floors
from dm_control.locomotion.tasks import go_to_target
from torchrl.envs.utils import check_env_specs

from tmt_dmc.sim.composer_wrapper import ComposerEnvWrapper
from tmt_dmc.walkers.quadruped import Quadruped

STAND_ACTION = np.tile([0.0, 0.9, -1.8], 4)


def make_composer_env(random_state=0):
  walker = Quadruped()
  arena = floors.Floor()
  task = go_to_target.GoToTarget(
    walker=walker, arena=arena, physics_timestep=0.005, control_timestep=0.025
  )
  # Camera observables stay disabled (GoToTarget leaves them off): no OpenGL needed.
  return composer.Environment(task, random_state=random_state, strip_singleton_obs_buffer_dim=True)


def _fixed_actions(num_steps, seed=0, dtype=torch.float32):
  """A reproducible action sequence: the standing pose plus small joint-target noise.

  Larger noise (even 5% of the joint ranges) lets the hind legs fold until a calf
  touches the floor within a second, which GoToTarget treats as a fall.
  """
  generator = torch.Generator().manual_seed(seed)
  noise = torch.rand((num_steps, 12), generator=generator, dtype=dtype) * 2 - 1
  return torch.as_tensor(STAND_ACTION, dtype=dtype) + 0.03 * noise


def _observations_after(env, seed, actions):
  """Observations of a reset under `seed` followed by `actions`, stacked per key."""
  env.set_seed(seed)
  tensordict = env.reset()
  keys = list(env.observation_spec.keys())
  trajectory = [tensordict.select(*keys).clone()]
  for action in actions:
    tensordict["action"] = action
    tensordict = env.step(tensordict)["next"]
    trajectory.append(tensordict.select(*keys).clone())
  return torch.stack(trajectory)


@pytest.mark.parametrize("dtype", [None, torch.float32])
def test_check_env_specs(dtype):
  env = ComposerEnvWrapper(make_composer_env(), dtype=dtype)
  check_env_specs(env, seed=0)
  expected = torch.float64 if dtype is None else dtype
  for key, spec in env.observation_spec.items():
    assert spec.dtype == expected, key
  assert env.action_spec.dtype == expected
  assert env.reward_spec.dtype == expected
  assert env.action_spec.shape == (12,)


def test_rollout():
  env = ComposerEnvWrapper(make_composer_env(), dtype=torch.float32)
  actions = iter(_fixed_actions(20))
  rollout = env.rollout(20, policy=lambda td: td.set("action", next(actions)))
  assert rollout.batch_size == (20,), "the near-standing walker's episode ended early"
  assert rollout["next", "reward"].shape == (20, 1)
  assert not rollout["next", "done"].any()
  for key in env.observation_spec.keys():
    assert rollout["next", key].dtype == torch.float32, key
    assert torch.isfinite(rollout["next", key]).all(), key
  # Random joint targets make the walker fall within a few steps: TorchRL resets it, and
  # a fall (discount 0) is reported as terminated, not truncated (no time limit here).
  torch.manual_seed(0)
  random_rollout = env.rollout(30, break_when_any_done=False)
  assert random_rollout.batch_size == (30,)
  done = random_rollout["next", "done"]
  assert done.any()
  assert torch.equal(random_rollout["next", "terminated"], done)
  assert not random_rollout["next", "truncated"].any()


def test_same_seed_same_observations():
  env = ComposerEnvWrapper(make_composer_env(), dtype=torch.float32)
  actions = _fixed_actions(10)
  first = _observations_after(env, 7, actions)
  second = _observations_after(env, 7, actions)
  assert (first == second).all()
  # A second environment, built independently, reproduces them too.
  other_env = ComposerEnvWrapper(make_composer_env(random_state=123), dtype=torch.float32)
  assert (_observations_after(other_env, 7, actions) == first).all()


def test_different_seed_different_observations():
  env = ComposerEnvWrapper(make_composer_env(), dtype=torch.float32)
  actions = _fixed_actions(10)
  first = _observations_after(env, 7, actions)
  second = _observations_after(env, 8, actions)
  # GoToTarget draws the walker's spawn point and the target from the seeded RNG.
  assert not torch.equal(first["walker/target"][0], second["walker/target"][0])
  assert not (first == second).all()


def test_composer_random_state_seeds_first_episode():
  first = ComposerEnvWrapper(make_composer_env(random_state=5)).reset()
  second = ComposerEnvWrapper(make_composer_env(random_state=5)).reset()
  third = ComposerEnvWrapper(make_composer_env(random_state=6)).reset()
  assert (first == second).all()
  assert not np.allclose(first["walker/target"].numpy(), third["walker/target"].numpy())


def test_rejects_suite_environments():
  from dm_control import suite

  with pytest.raises(TypeError, match="composer.Environment"):
    ComposerEnvWrapper(suite.load("cartpole", "balance"))


def test_rejects_integer_dtype():
  with pytest.raises(ValueError, match="floating"):
    ComposerEnvWrapper(make_composer_env(), dtype=torch.int64)
