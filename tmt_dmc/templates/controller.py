"""`TemplateController`: one trained motion controller, its phase clock and value function.

A template controller pi(a | s, phi, c) imitates one cyclic motion from any phase. It
acts on the observation vector of `tmt_dmc.sim.observations` (batched, or one Composer
world at a time), reports its phase, and exposes its value V(s, phi).
"""

import os

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from tmt_dmc import motions
from tmt_dmc.sim import observations
from tmt_dmc.templates import checkpoint, networks


class PhaseClock:
  """The motion phase of N worlds: advances with the motion's period, starts anywhere."""

  def __init__(self, period, control_timestep, num_worlds=1):
    if period <= 0.0:
      raise ValueError(f"period must be positive seconds, got {period}")
    self.period = float(period)
    self.control_timestep = float(control_timestep)
    self.phase = np.zeros(num_worlds)

  def start(self, phase, worlds=None):
    """Sets the phase (in [0, 1)) of `worlds` (all by default): TMT's destination omega."""
    index = slice(None) if worlds is None else worlds
    self.phase[index] = motions.check_phase(phase)

  def advance(self):
    self.phase = (self.phase + self.control_timestep / self.period) % 1.0
    return self.phase


class TemplateController:
  """A trained template: `act` maps observations to residual actions in [-1, 1]^12."""

  def __init__(self, payload, where="checkpoint"):
    checkpoint.check_weights(payload, where)
    config = payload["config"]
    required = ("motion", "observation_size", "hidden", "action_scale")
    missing = [k for k in required if k not in config]
    if missing:
      raise ValueError(
        f"{where}: not a template checkpoint: its config lacks {missing} (a template's "
        f"config holds {list(required)})"
      )
    if "motion_hash" not in payload["metadata"]:
      raise ValueError(f"{where}: not a template checkpoint: its metadata lacks 'motion_hash'")
    self.name = config["motion"]
    try:
      self.motion = motions.get(self.name)
    except ValueError as error:
      raise ValueError(f"{where}: {error}") from error
    expected = payload["metadata"]["motion_hash"]
    if checkpoint.motion_hash(self.motion) != expected:
      raise ValueError(
        f"{where}: trained on a different {self.name!r} reference motion (hash {expected}, "
        f"the installed motion hashes to {checkpoint.motion_hash(self.motion)}); retrain with "
        f"python -m tmt_dmc.templates.train --motion={self.name}"
      )
    if config["observation_size"] != observations.SIZE:
      raise ValueError(
        f"{where}: expects observations of size {config['observation_size']}, "
        f"this version's are {observations.SIZE}"
      )
    self.config = config
    self.metadata = payload["metadata"]
    self.content_hash = checkpoint.content_hash(payload)
    self.payload = payload  # to rebuild this template elsewhere (e.g. on Ray workers)
    self.action_scale = config["action_scale"]
    self.actor, self.critic, self.normalizer = networks.make_networks(
      config["observation_size"], hidden=config["hidden"]
    )
    try:
      self.actor.load_state_dict(payload["actor"])
      self.critic.load_state_dict(payload["critic"])
    except (RuntimeError, KeyError, TypeError) as error:
      raise ValueError(
        f"{where}: its weights do not fit the networks its config describes (hidden "
        f"{config['hidden']}, observations {config['observation_size']}): {error}"
      ) from error
    self.actor.eval()
    self.critic.eval()
    # The normalized MLP that gives the TanhNormal's loc: a deterministic action is
    # tanh(loc) clamped 1e-6 inside +-1 (TorchRL's `deterministic_sample` for low=-1,
    # high=1, its safe tanh, bit for bit; the clamp binds on saturated joints), and
    # calling the plain module skips the TensorDict and distribution plumbing, which
    # costs several times the MLP at the batch sizes a population uses.
    self._loc_module = self.actor.module[0].module[0]

  @property
  def period(self):
    return self.motion.period

  def _as_tensor(self, observation):
    tensor = torch.as_tensor(np.asarray(observation, dtype=np.float32))
    return tensor[None] if tensor.ndim == 1 else tensor

  @torch.no_grad()
  def act(self, observation, deterministic=True):
    """Residual actions (N, 12) for observations (N, SIZE) or (SIZE,)."""
    obs = self._as_tensor(observation)
    if deterministic:
      loc = self._loc_module(obs)
      limit = 1.0 - torch.finfo(loc.dtype).resolution
      action = torch.tanh(loc).clamp(-limit, limit)
    else:
      td = TensorDict({"observation": obs}, batch_size=obs.shape[:1])
      with set_exploration_type(ExplorationType.RANDOM):
        action = self.actor(td)["action"]
    action = action.numpy()
    return action[0] if np.ndim(observation) == 1 else action

  @torch.no_grad()
  def value(self, observation):
    """V(s, phi) (N,) for observations (N, SIZE) or a scalar for one (SIZE,)."""
    obs = self._as_tensor(observation)
    td = TensorDict({"observation": obs}, batch_size=obs.shape[:1])
    value = self.critic(td)["state_value"].reshape(-1).numpy()
    return value[0] if np.ndim(observation) == 1 else value

  def policy_module(self):
    """The actor as a TensorDictModule, for TorchRL collectors and `env.rollout`."""
    return self.actor


def load(name_or_path):
  """A shipped template by motion name (`load("trot")`), or any checkpoint by path."""
  if name_or_path in motions.MOTIONS:
    path = checkpoint.shipped_path(name_or_path)
    if not os.path.exists(path):
      raise FileNotFoundError(
        f"no shipped template for {name_or_path!r} at {path}; train one with "
        f"python -m tmt_dmc.templates.train --motion={name_or_path} --ship"
      )
  elif str(name_or_path).endswith(".pt"):
    path = name_or_path
  else:
    raise ValueError(
      f"unknown template {name_or_path!r}: give a motion name ({', '.join(motions.MOTIONS)}) "
      "or a .pt checkpoint path"
    )
  return TemplateController(checkpoint.load(path), where=path)
