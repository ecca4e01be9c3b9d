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

from tmt_dmc import characters, motions
from tmt_dmc.sim import observations
from tmt_dmc.templates import checkpoint, networks
from tmt_dmc.templates.config import PPOConfig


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
  """A trained template: `act` maps observations to residual actions in [-1, 1]^J."""

  def __init__(self, payload, where="checkpoint"):
    checkpoint.check_weights(payload, where)
    raw = payload["config"]
    required = ("motion", "observation_size", "hidden", "action_scale")
    missing = [k for k in required if k not in raw]
    if missing:
      raise ValueError(
        f"{where}: not a template checkpoint: its config lacks {missing} (a template's "
        f"config holds {list(required)})"
      )
    if "motion_hash" not in payload["metadata"]:
      raise ValueError(f"{where}: not a template checkpoint: its metadata lacks 'motion_hash'")
    # Every template checkpoint, of any version, reads through its procedure's `from_dict`
    # (PPO for those that name none: every checkpoint from before SAC's).
    config = _config_class(raw, where).from_dict(raw, where=where)
    self.name = config.motion
    self.motion = motion_of(payload, where)
    expected = payload["metadata"]["motion_hash"]
    if checkpoint.motion_hash(self.motion) != expected:
      raise ValueError(
        f"{where}: trained on a different {self.name!r} reference motion (hash {expected}, "
        f"the installed motion hashes to {checkpoint.motion_hash(self.motion)}); retrain with "
        f"python -m tmt_dmc.templates.train --motion={self.name}"
      )
    self.character = characters.get(self.motion.character)
    size = observations.layout(self.character).size
    if config.observation_size != size:
      raise ValueError(
        f"{where}: expects observations of size {config.observation_size}, this version's "
        f"for the {self.character.name!r} character are {size}"
      )
    self.config = config  # a PPOConfig, or a `sac.SACConfig`
    self.path = where  # the checkpoint it was loaded from
    self.metadata = payload["metadata"]
    self.content_hash = checkpoint.content_hash(payload)
    self.payload = payload  # to rebuild this template elsewhere (e.g. on Ray workers)
    self.action_scale = config.env.action_scale
    if isinstance(config, PPOConfig):
      self._load_ppo(payload, where)
    else:
      self._load_sac(payload, where)

  def _load_ppo(self, payload, where):
    config = self.config
    self.actor, self.critic, self.normalizer = networks.make_networks(
      config.observation_size,
      action_size=self.character.num_joints,
      hidden=config.hidden,
      activation=config.activation,
    )
    _load_weights(self, payload, where)
    # The normalized MLP that gives the TanhNormal's loc: a deterministic action is
    # tanh(loc) clamped 1e-6 inside +-1 (TorchRL's `deterministic_sample` for low=-1,
    # high=1, its safe tanh, bit for bit; the clamp binds on saturated joints), and
    # calling the plain module skips the TensorDict and distribution plumbing, which
    # costs several times the MLP at the batch sizes a population uses.
    self._loc_module = self.actor.module[0].module[0]
    self._twin_critics = None

  def _load_sac(self, payload, where):
    from tmt_dmc.templates import sac  # noqa: PLC0415 - only SAC templates need it

    self.actor, self.critic, self.normalizer = sac.make_networks(
      self.config, self.character.num_joints
    )
    _load_weights(self, payload, where, critic=False)
    try:  # the two critics' parameters, each stacked over the pair
      self._twin_critics = TensorDict(payload["critic"], batch_size=[2]).unflatten_keys(".")
      self._twin_critics[0].to_module(self.critic)
    except (RuntimeError, KeyError, ValueError) as error:
      raise ValueError(f"{where}: its critics do not fit its config's networks: {error}") from error
    self.critic.eval()
    parameters = sac.deterministic_loc(self.actor)
    self._loc_module = lambda observation: parameters(observation)[0]

  @property
  def period(self):
    return self.motion.period

  def _as_tensor(self, observation):
    tensor = torch.as_tensor(np.asarray(observation, dtype=np.float32))
    return tensor[None] if tensor.ndim == 1 else tensor

  @torch.no_grad()
  def act(self, observation, deterministic=True):
    """Residual actions (N, J), J joints of the character, for observations (N, SIZE) or (SIZE,)."""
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
    """V(s, phi) (N,) for observations (N, SIZE) or a scalar for one (SIZE,); a SAC
    template's is min_i Q_i(s, mu(s)), at its deterministic action."""
    obs = self._as_tensor(observation)
    td = TensorDict({"observation": obs}, batch_size=obs.shape[:1])
    if self._twin_critics is None:
      value = self.critic(td)["state_value"]
    else:
      td["action"] = torch.as_tensor(self.act(obs.numpy()))
      pair = []
      for k in range(2):
        with self._twin_critics[k].to_module(self.critic):
          pair.append(self.critic(td.clone())["state_action_value"])
      value = torch.minimum(*pair)
    value = value.reshape(-1).numpy()
    return value[0] if np.ndim(observation) == 1 else value

  def policy_module(self):
    """The actor as a TensorDictModule, for TorchRL collectors and `env.rollout`."""
    return self.actor


def _config_class(raw, where):
  """The settings type of a checkpoint's `config`: by its `algorithm` (PPO if none)."""
  algorithm = raw.get("algorithm", "ppo")
  if algorithm == "ppo":
    return PPOConfig
  if algorithm == "sac":
    from tmt_dmc.templates import sac  # noqa: PLC0415 - only SAC templates need it

    return sac.SACConfig
  raise ValueError(f"{where}: a template trained by {algorithm!r}; known: ppo, sac")


def _load_weights(template, payload, where, critic=True):
  """Loads the actor's (and the critic's) weights, or a ValueError naming the networks."""
  config = template.config
  try:
    template.actor.load_state_dict(payload["actor"])
    if critic:
      template.critic.load_state_dict(payload["critic"])
  except (RuntimeError, KeyError, TypeError) as error:
    raise ValueError(
      f"{where}: its weights do not fit the networks its config describes (hidden "
      f"{config.hidden}, {config.activation}, observations {config.observation_size}): {error}"
    ) from error
  template.actor.eval()
  template.critic.eval()


def motion_of(payload, where="checkpoint"):
  """A checkpoint's motion: the registered one of its name, or else the clip it carries
  (a template trained on a user's clip keeps the clip, and registers it on loading)."""
  name = payload["config"]["motion"]
  clip = payload.get("motion_clip")
  if clip is not None and name not in motions.names():
    motion = motions.motion_from_arrays(clip, f"{where} (its motion clip)")
    motions.register(motion)
  try:
    motion = motions.get(name)
  except ValueError as error:
    raise ValueError(
      f"{where}: a template of {name!r}, which is not registered ({error})"
    ) from error
  characters.check_same(
    motion.character, payload.get("metadata", {}).get("character"), f"{where}'s template"
  )
  return motion


def path_for(name_or_path, path=None):
  """The checkpoint file of a template: `<path>/<name>.pt` in a folder of templates, a
  `.pt` path as given, or the shipped template of a built-in motion."""
  name_or_path = str(name_or_path)
  if path is not None:
    found = os.path.join(path, f"{name_or_path}.pt")
    if not os.path.exists(found):
      present = (
        sorted(f for f in os.listdir(path) if f.endswith(".pt")) if os.path.isdir(path) else []
      )
      raise FileNotFoundError(
        f"no template {name_or_path!r} in {path} (expected {found}; the folder has "
        f"{present or 'no .pt files'})"
      )
    return found
  if name_or_path.endswith(".pt"):
    return name_or_path
  if name_or_path in motions.MOTIONS:
    found = checkpoint.shipped_path(name_or_path)
    if not os.path.exists(found):
      raise FileNotFoundError(
        f"no shipped template for {name_or_path!r} at {found}; train one with "
        f"python -m tmt_dmc.templates.train --motion={name_or_path} --ship"
      )
    return found
  raise ValueError(
    f"unknown template {name_or_path!r}: give a built-in motion ({', '.join(motions.MOTIONS)}), "
    "a .pt checkpoint path, or the folder of your templates (path=..., --templates_dir)"
  )


def load(name_or_path, path=None):
  """A template: `load("trot")` (shipped), `load("bound", path="my_templates")` (a folder
  of `<motion>.pt` checkpoints) or `load("runs/bound/checkpoint.pt")`."""
  where = path_for(name_or_path, path)
  return TemplateController(checkpoint.load(where), where=where)


def load_all(vocabulary, templates_dir=None):
  """{motion: template} of a vocabulary: each from `templates_dir` when it holds one, else
  the shipped template; every template must be of one character."""
  loaded = {}
  for name in vocabulary:
    folder = templates_dir
    if folder is not None and not os.path.exists(os.path.join(folder, f"{name}.pt")):
      folder = None  # a built-in motion not retrained there: the shipped one
    loaded[name] = load(name, folder)
  found = sorted({template.character.name for template in loaded.values()})
  if len(found) > 1:
    raise ValueError(f"templates of one character are needed; {list(vocabulary)} are of {found}")
  return loaded


def vocabulary_from_flag(values, templates_dir=None, flag="--vocab"):
  """(names, {name: template}) of a command's vocabulary: registered motion names, `.npz`
  clip paths (registered here) or motions whose templates lie in `templates_dir`.

  Raises:
    absl.app.UsageError: naming the flag, for an empty list or an entry with no template.
  """
  from absl import app

  if not values:
    raise app.UsageError(f"{flag} needs at least one motion")
  try:
    names = [motions.resolve(v) if motions.is_clip_path(v) else str(v) for v in values]
    return names, load_all(names, templates_dir)
  except (ValueError, FileNotFoundError) as error:
    raise app.UsageError(f"{flag}: {error}") from error
