"""Gating Network baseline: a learned softmax mixture of the k frozen templates' actions.

The paper's second baseline, a mixture of experts after ScaDiver's `MOEPolicyAdditive`
and MCP: a gating network w(s, requested motion) gives softmax weights over the k
FROZEN templates, and the action is composed additively from the templates' actions.

Each template's action is a residual over ITS OWN reference at ITS OWN phase, so the mix
is composed in absolute joint targets, ref_i(phase_i) + scale * a_i, and expressed as a
residual over the active (requested) motion's reference at the world's phase, which is
what the world steps: target_i = (ref_i(phase_i) + scale * a_i - ref_active(phase)) /
scale, action = sum_i w_i target_i (the active template's target is its action
exactly). The world clips that residual to [-1, 1], as it clips every template's.

Every template keeps a phase clock per world, advancing with its period; the active
template's is the world's phase, the others start (and restart at each request) at the
phase of their cycle whose pose is nearest the character's (`common.nearest_phase`).
A template sees the world's observation with its own phase and, when not active, its
nominal directive (its speed, no turning). A request switches the world at once to the
destination, at the nearest-pose phase: no tensor, no waiting; the gate then moves the
weight from the templates that can hold the character to the requested one.

The gate sees the world's observation and a one-hot code of the requested motion; its
logits start with a bias of `gate_prior` towards the requested template (so that
training starts from "play the requested template"). It is trained with PPO (the
templates' loop) on random motion requests, rewarded with the requested motion's
imitation reward; the frozen templates run inside the environment (`expert_targets`),
so only the gate and its Gaussian's scale learn. When the vocabulary grows the gate's
output (and input) grow: it is RE-TRAINED from scratch; the cumulative cost is the
templates' training plus every step's gate training.
"""

import numpy as np
import torch
from tensordict.nn import (
  AddStateIndependentNormalScale,
  TensorDictModule,
  TensorDictSequential,
)
from torch import nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator

from tmt_dmc import characters
from tmt_dmc.baselines import common
from tmt_dmc.sim import observations
from tmt_dmc.templates import networks

STRATEGY = "gating"


def mix(weights, targets):
  """sum_i w_i target_i: weights (..., k), targets (..., k, J) -> (..., J)."""
  return (weights.unsqueeze(-1) * targets).sum(-2)


class GateMix(nn.Module):
  """observation, expert targets -> (composed mean action, gate weights)."""

  def __init__(self, normalizer, body, count, prior):
    super().__init__()
    self.normalizer = normalizer
    self.body = body
    self.count = count
    self.prior = float(prior)

  def weights(self, observation):
    logits = self.body(self.normalizer(observation))
    # The observation ends with the requested motion's one-hot code.
    logits = logits + self.prior * observation[..., -self.count :]
    return torch.softmax(logits, dim=-1)

  def forward(self, observation, expert_targets):
    weights = self.weights(observation)
    return mix(weights, expert_targets), weights


class ExpertMix:
  """The gating baseline's core: phase clocks of every template and their targets."""

  def __init__(self, templates, vocabulary, action_scale=0.4):
    self.names = tuple(vocabulary)
    self.templates = {m: templates[m] for m in self.names}
    self.count = len(self.names)
    self.motions = tuple(self.templates[m].motion for m in self.names)
    self.character = characters.get(self.motions[0].character)
    self.slices = observations.layout(self.character).slices
    self.periods = np.array([m.period for m in self.motions])
    self.nominal = np.array([common.nominal_directive(m) for m in self.motions])
    self.action_scale = float(action_scale)
    self.pending = {}  # requests switch at once: nothing ever waits
    self.clocks = np.zeros((0, self.count))

  def observation_shapes(self):
    joints = self.character.num_joints
    return {
      "observation": (observation_size(self.count, self.character),),
      "expert_targets": (self.count, joints),
    }

  def busy(self, worlds):
    return np.zeros(worlds.num_worlds, dtype=bool)

  def requested(self, worlds):
    return worlds.active.copy()

  def _match_clocks(self, worlds, index):
    joints = worlds.physics.qpos[index][:, worlds.index.joint_qpos]
    for k, motion in enumerate(self.motions):
      self.clocks[index, k] = common.nearest_phase(motion, joints)

  def reset(self, worlds, index):
    if len(self.clocks) != worlds.num_worlds:
      self.clocks = np.zeros((worlds.num_worlds, self.count))
    index = np.asarray(index, dtype=np.int64)
    if len(index) == 0:
      return
    self._match_clocks(worlds, index)
    self.clocks[index, worlds.active[index]] = worlds.phase[index]

  def request(self, worlds, index, destination, directives):
    index = np.asarray(index, dtype=np.int64)
    directives = np.asarray(directives, dtype=np.float64).reshape(len(index), 2)
    same = worlds.active[index] == destination
    worlds.directive[index[same]] = directives[same]
    moving = index[~same]
    if len(moving) == 0:
      return
    source_phase = worlds.phase[moving].copy()
    source = worlds.active[moving].copy()
    self._match_clocks(worlds, moving)
    self.clocks[moving, source] = source_phase
    worlds.switch(moving, destination, self.clocks[moving, destination], directives[~same])

  def after_step(self, worlds, index):
    index = np.asarray(index, dtype=np.int64)
    if len(index) == 0:
      return
    dt = worlds.control_timestep
    self.clocks[index] = (self.clocks[index] + dt / self.periods[None, :]) % 1.0
    self.clocks[index, worlds.active[index]] = worlds.phase[index]

  def expert_targets(self, worlds, base):
    """(N, k, J): each template's absolute target as a residual over the active reference."""
    label_reference = worlds.reference_joint_angles()
    joints = self.character.num_joints
    targets = np.zeros((worlds.num_worlds, self.count, joints), dtype=np.float32)
    angle = 2.0 * np.pi * self.clocks
    for k, name in enumerate(self.names):
      active = worlds.active == k
      rows = base.copy()
      rows[:, self.slices["phase"]] = np.stack([np.sin(angle[:, k]), np.cos(angle[:, k])], -1)
      rows[:, self.slices["directive"]] = self.nominal[k]
      rows[active] = base[active]  # the active template sees the world's own observation
      action = self.templates[name].act(rows)
      absolute = self.motions[k].joint_angles(self.clocks[:, k]) + self.action_scale * action
      target = (absolute - label_reference) / self.action_scale
      target[active] = action[active]  # exactly its action, without rounding
      targets[:, k] = target
    return targets

  def observe(self, worlds):
    base = worlds.observe()
    gate_input = np.concatenate([base, common.one_hot(worlds.active, self.count)], axis=1)
    return {"observation": gate_input, "expert_targets": self.expert_targets(worlds, base)}

  def world_action(self, worlds, action):
    return np.asarray(action, dtype=np.float64)

  def reward(self, worlds, result):
    return result["reward"].copy()  # the active (requested) motion's imitation reward


def observation_size(count, character=characters.DEFAULT):
  """The gate's input: the character's observation and the requested motion's one-hot."""
  return observations.layout(character).size + count


def default_config(templates, vocabulary, **overrides):
  config = {
    **common.PPO_DEFAULTS,
    "strategy": STRATEGY,
    "vocabulary": list(vocabulary),
    "templates": {m: templates[m].content_hash for m in vocabulary},
    "gate_prior": 3.0,
    "initial_log_std": -2.0,
    "observation_size": observation_size(len(vocabulary), common.character_of(vocabulary)),
  }
  config.update(overrides)
  return config


def make_networks(config):
  """(actor, critic, normalizer): the gate as a TorchRL actor over the composed action."""
  size, count = config["observation_size"], len(config["vocabulary"])
  normalizer = networks.ObservationNormalizer(size)
  gate_body = MLP(
    in_features=size, out_features=count, num_cells=list(config["hidden"]), activation_class=nn.ELU
  )
  with torch.no_grad():  # start from the prior: the requested template
    gate_body[-1].weight.mul_(0.01)
    gate_body[-1].bias.zero_()
  gate = GateMix(normalizer, gate_body, count, config["gate_prior"])
  module = TensorDictSequential(
    TensorDictModule(
      gate, in_keys=["observation", "expert_targets"], out_keys=["loc", "gate_weights"]
    ),
    TensorDictModule(
      AddStateIndependentNormalScale(
        common.num_joints(config), scale_lb=1e-3, init_value=config["initial_log_std"]
      ),
      in_keys=["loc"],
      out_keys=["loc", "scale"],
    ),
  )
  actor = ProbabilisticActor(
    module,
    in_keys=["loc", "scale"],
    distribution_class=IndependentNormal,
    return_log_prob=True,
  )
  value_body = MLP(
    in_features=size, out_features=1, num_cells=list(config["hidden"]), activation_class=nn.ELU
  )
  critic = ValueOperator(networks.Normalized(normalizer, value_body), in_keys=["observation"])
  return actor, critic, normalizer


def _check_templates(config, templates):
  hashes = {m: templates[m].content_hash for m in config["vocabulary"]}
  if config["templates"] != hashes:
    raise ValueError(
      f"this gate was trained over templates {config['templates']}; these are {hashes}"
    )


def train(
  templates,
  vocabulary,
  run_dir,
  budget_hours,
  budget_frames=None,
  progress=True,
  label=None,
  snapshots=(),
  **overrides,
):
  """Trains (or resumes, or reuses) the gate over the frozen `templates` of `vocabulary`."""
  vocabulary = common.check_vocabulary(vocabulary)
  config = default_config(templates, vocabulary, **overrides)
  return common.train_policy(
    config,
    run_dir,
    lambda: ExpertMix(templates, vocabulary, config["action_scale"]),
    make_networks,
    budget_hours,
    budget_frames=budget_frames,
    progress=progress,
    label=label,
    snapshots=snapshots,
  )


def controller(payload, templates, seed=0):
  """The trained gate and its templates as a controller for `evaluate_pairs`."""
  config = payload["config"]
  _check_templates(config, templates)
  actor, critic, _ = make_networks(config)
  actor.load_state_dict(payload["actor"])
  critic.load_state_dict(payload["critic"])
  actor.eval()
  core = ExpertMix(templates, config["vocabulary"], config["action_scale"])
  return common.PolicyController(
    core, common.deterministic_policy(actor), templates=core.templates, seed=seed
  )
