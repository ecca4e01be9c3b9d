"""Soft actor-critic templates: another training procedure behind the same interface.

A template trained here is off-policy (TorchRL's `SACLoss`: twin Q networks, a learned
entropy temperature, Polyak-averaged targets, a replay buffer) where the others are PPO.
Its actor is a `TanhNormal` policy with a state-dependent scale, its critic two
Q(s, phi, c, a) networks; `TemplateController` loads it like any template (its value is
min_i Q_i(s, mu(s))), so that the tensor and the unified controller use it without knowing
how it was trained. `python -m tmt_dmc.templates.train_sac` is the command-line front end.

The observation statistics are measured once, on the warm-up frames, and then fixed: the
Q targets of old and new samples see one scaling (a running normalizer would move them
under the replay buffer). A resumed run restores the networks, the temperature, the
optimizer and the counters, not the replay buffer, which refills with `warmup_frames` of
the current policy first.
"""

import dataclasses
import os
import time
import typing

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate
from torchrl.record.loggers import CSVLogger

from tmt_dmc import characters, motions, progress, utils
from tmt_dmc import config as settings
from tmt_dmc.sim import BatchedQuadrupedEnv, observations
from tmt_dmc.sim.collection import LeanCollector
from tmt_dmc.sim.env import EnvConfig
from tmt_dmc.templates import checkpoint, networks
from tmt_dmc.templates.config import Activation, RunConfig, training_env

# The keys of a transition that the loss reads: what the replay buffer keeps.
TRANSITION_KEYS = (
  "observation",
  "action",
  ("next", "observation"),
  ("next", "reward"),
  ("next", "done"),
  ("next", "terminated"),
)


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """What a soft actor-critic template is trained with: recorded in its checkpoint (with
  `algorithm`, which tells `TemplateController` how to rebuild it)."""

  algorithm: typing.Literal["sac"] = dataclasses.field(default="sac", metadata={"flag": None})
  """The training procedure (recorded, not chosen)."""
  motion: str = "biped_stand"
  """Motion to imitate."""
  num_worlds: int = 32
  """Batched worlds."""
  steps_per_batch: int = 4
  """Control steps per world between two rounds of updates."""
  updates_per_batch: int = 32
  """Gradient steps per round (one per 4 frames at the defaults)."""
  batch_size: int = 512
  """Transitions per gradient step."""
  buffer_size: int = 300_000
  """Replay buffer capacity, transitions."""
  learning_rate: float = 3e-4
  """Adam learning rate of the actor, the critics and the temperature."""
  gamma: float = 0.97
  """Discount."""
  target_update: float = 0.005
  """Polyak rate of the target critics (tau)."""
  initial_alpha: float = 0.05
  """Initial entropy temperature (then learned, for an entropy of -1 per joint)."""
  initial_scale: float = 0.3
  """The policy's initial standard deviation before the tanh."""
  warmup_frames: int = 8192
  """Frames collected before the first update (the observation statistics' sample)."""
  seed: int = 0
  """Seed."""
  env: EnvConfig = dataclasses.field(default_factory=training_env)
  """The training environment's task (flattened, as `PPOConfig.env`)."""
  hidden: tuple[int, ...] = (512, 512)
  """Hidden layer widths of the actor's and the critics' MLPs."""
  activation: Activation = "relu"
  """The nonlinearity between their hidden layers."""
  observation_size: int = dataclasses.field(default=observations.SIZE, metadata={"flag": None})
  """Size of the observation vector the networks take (recorded, not chosen)."""

  def __post_init__(self):
    networks.activation_class(self.activation)  # a clear error for an unknown one
    for name in ("num_worlds", "steps_per_batch", "updates_per_batch", "batch_size"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"{name} must be at least 1; got {getattr(self, name)}")
    if self.buffer_size < self.batch_size:
      raise ValueError(f"buffer_size {self.buffer_size} is below batch_size {self.batch_size}")
    if not 0.0 < self.target_update <= 1.0:
      raise ValueError(f"target_update must be in (0, 1]; got {self.target_update}")

  @classmethod
  def from_dict(cls, config, where="checkpoint"):
    return settings.from_dict(cls, config, where=where)

  def to_dict(self):
    return settings.to_dict(self)

  def replace(self, **changes):
    return settings.replace(self, **changes)


class QNetwork(nn.Module):
  """Q(s, a): an MLP of the normalized observation and the action."""

  def __init__(self, normalizer, body):
    super().__init__()
    self.normalizer = normalizer
    self.body = body

  def forward(self, observation, action):
    return self.body(torch.cat([self.normalizer(observation), action], dim=-1))


def make_networks(config, action_size):
  """(actor, critic, normalizer) of a `SACConfig`: the critic is one Q network, which the
  loss turns into two (and the controller loads two)."""
  normalizer = networks.ObservationNormalizer(config.observation_size)
  activation = networks.activation_class(config.activation)
  body = MLP(
    in_features=config.observation_size,
    out_features=2 * action_size,
    num_cells=list(config.hidden),
    activation_class=activation,
  )
  with torch.no_grad():  # starts as the reference motion plus the initial noise
    body[-1].weight.mul_(0.01)
    body[-1].bias.zero_()
  policy = nn.Sequential(
    networks.Normalized(normalizer, body),
    NormalParamExtractor(scale_mapping=f"biased_softplus_{config.initial_scale}"),
  )
  actor = ProbabilisticActor(
    TensorDictModule(policy, in_keys=["observation"], out_keys=["loc", "scale"]),
    in_keys=["loc", "scale"],
    distribution_class=TanhNormal,
    distribution_kwargs={"low": -1.0, "high": 1.0},
  )
  q_body = MLP(
    in_features=config.observation_size + action_size,
    out_features=1,
    num_cells=list(config.hidden),
    activation_class=activation,
  )
  critic = ValueOperator(
    QNetwork(normalizer, q_body),
    in_keys=["observation", "action"],
    out_keys=["state_action_value"],
  )
  return actor, critic, normalizer


def deterministic_loc(actor):
  """The module of `actor` (from `make_networks`) whose output's first half is the
  TanhNormal's loc: a deterministic action is its tanh."""
  return actor.module[0].module


@dataclasses.dataclass
class _Learner:
  """What the updates change: the networks, the loss (its twin critics and targets), the
  target updater and the optimizer."""

  config: SACConfig
  actor: nn.Module
  loss: SACLoss
  target: SoftUpdate
  optimizer: torch.optim.Optimizer


def _make_learner(config, actor, critic, action_size):
  """The loss and optimizer, once the observation statistics are set (the twin critics
  are copies of `critic` and its normalizer's buffers)."""
  loss = SACLoss(
    actor_network=actor,
    qvalue_network=critic,
    num_qvalue_nets=2,
    loss_function="l2",
    alpha_init=config.initial_alpha,
    target_entropy=-float(action_size),
  )
  loss.make_value_estimator(gamma=config.gamma)
  target = SoftUpdate(loss, tau=config.target_update)
  optimizer = torch.optim.Adam(loss.parameters(), lr=config.learning_rate)
  return _Learner(config, actor, loss, target, optimizer)


def _payload(learner, state, metadata, extra):
  """The checkpoint: the actor (its normalizer included), the twin critics' parameters as
  `critic` (each tensor stacked over the two), and what a resumed run needs."""
  frames, seconds = state["frames"], state["wall_seconds"]
  critic = learner.loss.qvalue_network_params.flatten_keys(".")
  targets = learner.loss.target_qvalue_network_params.flatten_keys(".")
  return {
    "config": learner.config.to_dict(),
    "actor": learner.actor.state_dict(),
    "critic": {key: value.detach().clone() for key, value in critic.items()},
    "metadata": {
      "samples": frames,
      "wall_hours": seconds / 3600.0,
      "samples_per_hour": frames / max(seconds, 1e-9) * 3600.0,
      "code_version": utils.code_version(),
      "date": time.strftime("%Y-%m-%d %H:%M:%S"),
      **metadata,
    },
    "target_critic": {key: value.detach().clone() for key, value in targets.items()},
    "log_alpha": learner.loss.log_alpha.detach().clone(),
    "optimizer": learner.optimizer.state_dict(),
    "iteration": state["iteration"],
    "torch_rng": torch.get_rng_state(),
    **extra,
  }


def _restore(learner, saved):
  """Loads a checkpoint's critics, targets, temperature and optimizer into `learner`."""
  for params, stored in (
    (learner.loss.qvalue_network_params, saved["critic"]),
    (learner.loss.target_qvalue_network_params, saved["target_critic"]),
  ):
    params.update_(TensorDict(stored, batch_size=[2]).unflatten_keys("."))
  learner.loss.log_alpha.data.copy_(saved["log_alpha"])
  learner.optimizer.load_state_dict(saved["optimizer"])


def _check_resumable(config, path):
  """The checkpoint at `path`, if trained with `config`; else a ValueError naming what
  differs."""
  if not os.path.exists(path):
    raise FileNotFoundError(f"--resume: no checkpoint at {path}")
  saved = checkpoint.load(path)
  stored = SACConfig.from_dict(saved["config"], where=path).to_dict()
  given = config.to_dict()
  if stored != given:
    differing = sorted(k for k in given.keys() | stored.keys() if stored.get(k) != given.get(k))
    raise ValueError(f"--resume: {path} was trained with other settings: {differing}")
  return saved


def train(config, run_dir, run=None):
  """Runs SAC on a `SACConfig`; returns the final checkpoint payload (also written to
  `run_dir/checkpoint.pt` every `run.checkpoint_every` rounds once the updates start).

  run: a `RunConfig`: its total_frames, max_hours, resume, checkpoint_every, threads and
  progress (the backend is this process's, the collection the lean collector's).
  """
  if not isinstance(config, SACConfig):
    raise TypeError(f"config must be a SACConfig; got {type(config).__name__}")
  run = RunConfig() if run is None else run
  motion = motions.get(config.motion)
  character = characters.get(motion.character)
  config = config.replace(observation_size=observations.layout(character).size)
  torch.manual_seed(config.seed)
  np.random.seed(config.seed)
  actor, critic, normalizer = make_networks(config, character.num_joints)
  path = os.path.join(run_dir, "checkpoint.pt")
  saved = _check_resumable(config, path) if run.resume else None
  state = {"frames": 0, "iteration": 0, "wall_seconds": 0.0}
  if saved is not None:
    checkpoint.check_same_reference(saved, checkpoint.motion_hash(motion), path)
    actor.load_state_dict(saved["actor"])  # the fixed observation statistics included
    state.update(
      frames=saved["metadata"]["samples"],
      iteration=saved["iteration"],
      wall_seconds=saved["metadata"]["wall_hours"] * 3600.0,
    )
    torch.set_rng_state(saved["torch_rng"])
  metadata = {"motion_hash": checkpoint.motion_hash(motion), "character": motion.character}
  extra = {} if config.motion in motions.MOTIONS else {"motion_clip": motions.clip_arrays(motion)}
  os.makedirs(run_dir, exist_ok=True)
  torch.set_num_threads(run.threads or utils.available_cores())
  seed = config.seed + state["iteration"]  # a resumed run does not replay its episodes
  env = BatchedQuadrupedEnv(
    config.num_worlds, seed=seed, num_threads=run.threads or 1, motion=motion, config=config.env
  )
  collector = LeanCollector(env, actor, config.num_worlds * config.steps_per_batch)
  buffer = ReplayBuffer(
    storage=LazyTensorStorage(config.buffer_size),
    batch_size=config.batch_size,
    generator=torch.Generator().manual_seed(seed),
  )
  rounds = _Rounds(config, run, run_dir, state, saved, character.num_joints)
  try:
    learner = rounds.loop(collector, buffer, actor, critic, normalizer, (metadata, extra))
  finally:
    collector.shutdown()
  final = _payload(learner, state, metadata, extra)
  checkpoint.save(path, final)
  return final


class _Rounds:
  """The collect-and-update loop of one run, with its log, bar and checkpoints."""

  def __init__(self, config, run, run_dir, state, saved, action_size):
    self.config, self.run, self.state, self.saved = config, run, state, saved
    self.action_size = action_size
    self.path = os.path.join(run_dir, "checkpoint.pt")
    self.logger = CSVLogger(exp_name=config.motion, log_dir=run_dir)
    self.warm_until = state["frames"] + config.warmup_frames

  def loop(self, collector, buffer, actor, critic, normalizer, extras):
    run, state = self.run, self.state
    bar = progress.BudgetBar(
      run.label or f"train {self.config.motion} (SAC)",
      run.total_frames,
      run.max_hours * 3600.0,
      spent_frames=state["frames"],
      spent_seconds=state["wall_seconds"],
      disable=not run.progress,
    )
    started = time.time() - state["wall_seconds"]
    learner = None
    for batch in collector:
      buffer.extend(batch.reshape(-1).select(*TRANSITION_KEYS))
      state["frames"] += batch.numel()
      state["iteration"] += 1
      if learner is None and state["frames"] >= self.warm_until:
        learner = self._start_learning(buffer, actor, critic, normalizer)
      losses = _update(learner, buffer) if learner is not None else {}
      state["wall_seconds"] = time.time() - started
      self._log(batch, losses)
      bar.update(batch.numel(), {"reward": f"{batch['next', 'reward'].mean().item():.3f}"})
      if learner is not None and state["iteration"] % run.checkpoint_every == 0:
        checkpoint.save(self.path, _payload(learner, state, *extras))
      if state["frames"] >= run.total_frames or state["wall_seconds"] > run.max_hours * 3600.0:
        break
    bar.close()
    if learner is None:  # the budget ended inside the warm-up
      learner = self._start_learning(buffer, actor, critic, normalizer)
    return learner

  def _start_learning(self, buffer, actor, critic, normalizer):
    """The learner, after the warm-up: the observation statistics of its frames (a new
    run) or of the checkpoint (a resumed one), then the loss built on them."""
    if self.saved is None:
      normalizer.update(buffer[:]["observation"])
    learner = _make_learner(self.config, actor, critic, self.action_size)
    if self.saved is not None:
      _restore(learner, self.saved)
    return learner

  def _log(self, batch, losses):
    frames = self.state["frames"]
    scalars = {
      "reward_per_step": batch["next", "reward"].mean().item(),
      "fall_rate": batch["next", "terminated"].float().mean().item(),
      "samples_per_hour": frames / max(self.state["wall_seconds"], 1e-9) * 3600.0,
      **{key: float(value) for key, value in losses.items()},
    }
    for key, value in scalars.items():
      self.logger.log_scalar(key, value, step=frames)


def _update(learner, buffer):
  """`updates_per_batch` gradient steps on replayed transitions, each followed by the
  targets' Polyak step; returns the mean losses and temperature."""
  totals = {"loss_actor": 0.0, "loss_qvalue": 0.0, "loss_alpha": 0.0, "alpha": 0.0}
  count = learner.config.updates_per_batch
  for _ in range(count):
    loss = learner.loss(buffer.sample())
    total = loss["loss_actor"] + loss["loss_qvalue"] + loss["loss_alpha"]
    learner.optimizer.zero_grad()
    total.backward()
    learner.optimizer.step()
    learner.target.step()
    for key in totals:
      totals[key] += loss[key].detach().item() / count
  return totals
