"""A TorchRL wrapper for `dm_control.composer.Environment` (the naive, one-world path).

TorchRL's `DMControlWrapper` accepts suite environments only (`dm_control.rl.control`)
and seeds them through `task._random`, which Composer tasks lack. Composer draws every
random number (episode initialisation, observation noise) from the environment's own
`random_state`, so seeding here reseeds that `np.random.RandomState` in place: the task,
walker initialisers and observation updater all hold references to that same object.

Example:
  env = composer.Environment(task, random_state=0, strip_singleton_obs_buffer_dim=True)
  torchrl_env = ComposerEnvWrapper(env, dtype=torch.float32)
  rollout = torchrl_env.rollout(100)
"""

import numpy as np
import torch
from dm_control import composer
from dm_control.suite.wrappers import pixels
from torchrl.data.tensor_specs import Composite
from torchrl.envs.libs.dm_control import DMControlWrapper, _dmcontrol_to_torchrl_spec_transform


def _composer_env(env):
  """The `composer.Environment` inside `env` (unwrapping dm_control's pixels wrapper)."""
  return env._env if isinstance(env, pixels.Wrapper) else env


class ComposerEnvWrapper(DMControlWrapper):
  """TorchRL wrapper for a `dm_control.composer.Environment`.

  Args:
    env: a `composer.Environment`, or a `dm_control.suite.wrappers.pixels.Wrapper` over one.

  Keyword Args:
    dtype: optional floating dtype (e.g. `torch.float32`) for every floating observation,
      the reward and the action. Composer produces float64 throughout; policies usually
      want float32. Defaults to `None` (keep dm_control's dtypes).
    All other keyword arguments (`from_pixels`, `pixels_only`, `frame_skip`, `device`, ...)
    are `DMControlWrapper`'s.

  Observation keys are Composer's, e.g. `"walker/joints_pos"`. Build the Composer
  environment with `strip_singleton_obs_buffer_dim=True` to get `(n,)` rather than
  `(1, n)` observations. An episode ending with discount 1 (Composer's time limit) is
  reported as truncated, any other ending (e.g. a fall) as terminated.
  """

  def __init__(self, env=None, *, dtype: torch.dtype | None = None, **kwargs):
    if dtype is not None and not dtype.is_floating_point:
      raise ValueError(f"dtype must be a floating dtype, got {dtype}.")
    # Passed through the constructor kwargs so `_build_env` stores it before `_make_specs`.
    kwargs["dtype"] = dtype
    super().__init__(env=env, **kwargs)

  def _check_kwargs(self, kwargs: dict):
    if "env" not in kwargs:
      raise TypeError("Could not find environment key 'env' in kwargs.")
    env = kwargs["env"]
    if not isinstance(_composer_env(env), composer.Environment):
      raise TypeError(
        "env is not a `dm_control.composer.Environment` (or a "
        f"`dm_control.suite.wrappers.pixels.Wrapper` over one), got {type(env)}."
      )

  def _build_env(self, env, dtype: torch.dtype | None = None, **kwargs):
    self._spec_dtype = dtype
    return super()._build_env(env, **kwargs)

  def _spec(self, dm_spec):
    """A TorchRL spec for a dm_env spec, with floating leaves cast to `self._spec_dtype`."""
    if isinstance(dm_spec, dict):
      return Composite({key: self._spec(item) for key, item in dm_spec.items()}, device=self.device)
    dtype = None
    if self._spec_dtype is not None and np.issubdtype(dm_spec.dtype, np.floating):
      dtype = self._spec_dtype
    return _dmcontrol_to_torchrl_spec_transform(dm_spec, dtype=dtype, device=self.device)

  def _make_specs(self, env) -> None:
    super()._make_specs(env)  # done specs, and the defaults for everything else
    if self._spec_dtype is None:
      return
    # The parent's conversion drops `dtype` for nested (dict) specs: redo the leaves.
    self.observation_spec = self._spec(self._env.observation_spec())
    reward_spec = self._spec(self._env.reward_spec())
    if len(reward_spec.shape) == 0:
      reward_spec.shape = torch.Size([1])
    self.reward_spec = reward_spec
    self.action_spec = self._spec(self._env.action_spec())

  def _set_seed(self, seed: int | None) -> None:
    if seed is None:
      return
    # Reseed in place: every Composer component holds this very RandomState object.
    # RandomState takes 32-bit seeds; TorchRL's seed chaining may produce larger ones.
    _composer_env(self._env).random_state.seed(int(seed) % 2**32)

  def __repr__(self) -> str:
    task = type(_composer_env(self._env).task).__name__
    return f"{type(self).__name__}(task={task}, batch_size={self.batch_size})"
