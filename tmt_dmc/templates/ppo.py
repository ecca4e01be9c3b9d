"""PPO for template controllers, built from TorchRL parts on the batched engine.

The loop reads like TorchRL's `sota-implementations/ppo` scripts: `Collector` over
`BatchedQuadrupedEnv`, `GAE`, `ClipPPOLoss`, a replay buffer with
`SamplerWithoutReplacement`, one readable loop with its phases timed. Large minibatches
keep the update from dominating on a CPU. `python -m tmt_dmc.templates.train` is the
command-line front end.
"""

import collections
import copy
import dataclasses
import os
import queue
import threading
import time

import numpy as np
import torch
from absl import logging
from tensordict.nn import set_interaction_type
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from torchrl.record.loggers import CSVLogger, TensorboardLogger

from tmt_dmc import characters, motions, progress, utils
from tmt_dmc.sim import BatchedQuadrupedEnv, observations
from tmt_dmc.sim.collection import LeanCollector
from tmt_dmc.templates import checkpoint, networks
from tmt_dmc.templates.config import BACKENDS, COLLECTIONS, PPO_KEYS, PPOConfig, RunConfig


def make_ray_collector(
  actor, env_kwargs, num_worlds, seed, frames_per_batch, total_frames, address, num_collectors
):
  """A TorchRL `RayCollector`: `num_collectors` remote workers, each a batched env."""
  import ray
  from torchrl.collectors.distributed import RayCollector

  factories = worker_env_factories(env_kwargs, num_worlds, seed, num_collectors)
  if not ray.is_initialized():
    if address:
      ray.init(address=address)
    else:
      ray.init(num_cpus=num_collectors, include_dashboard=False)
  return RayCollector(
    factories,
    policy=actor,
    frames_per_batch=frames_per_batch,
    total_frames=total_frames,
    sync=True,
    num_collectors=num_collectors,
    remote_configs={"num_cpus": 1, "memory": 1024**3},
    collector_kwargs={"trust_policy": True, "auto_register_policy_transforms": False},
  )


def worker_env_factories(env_kwargs, num_worlds, seed, num_collectors):
  """Per worker process, a picklable factory of its share of the worlds (`seeded_env`,
  seed + 1000 k): one physics thread each, since the workers are the parallelism.
  env_kwargs: `BatchedQuadrupedEnv`'s motion, config and init_states."""
  import functools

  if num_collectors < 1:
    raise ValueError(f"num_collectors must be at least 1, got {num_collectors}")
  if num_worlds % num_collectors:
    raise ValueError(f"num_worlds={num_worlds} must divide among {num_collectors} collectors")
  return [
    functools.partial(
      seeded_env,
      seed + 1000 * k,
      num_worlds=num_worlds // num_collectors,
      num_threads=1,
      seed=seed + 1000 * k,
      **env_kwargs,
    )
    for k in range(num_collectors)
  ]


def seeded_env(torch_seed, **env_kwargs):
  """A `BatchedQuadrupedEnv` built after seeding torch: in a collector's worker process,
  the generator that the policy samples its actions from then differs from worker to
  worker and replays under the same seed (a fresh process otherwise starts every worker
  from torch's one default seed, the same exploration noise in each)."""
  torch.manual_seed(torch_seed)
  return BatchedQuadrupedEnv(**env_kwargs)


def make_multiprocess_collector(
  actor, env_kwargs, num_worlds, seed, frames_per_batch, total_frames, num_collectors
):
  """TorchRL's `MultiSyncCollector`: `num_collectors` worker processes on this machine,
  each stepping its share of the worlds on one physics thread with its own policy copy.

  Beyond TorchRL's single-process loop: there, one Python thread runs the policy, the
  rewards and the observations between the physics threads' steps, and a core idles
  meanwhile; a worker per core keeps each core busy with its own worlds. Synchronous:
  nothing is stepped while the update runs, and the workers act with the weights of the
  last `update_policy_weights_()`, so PPO stays on-policy.
  """
  from torchrl.weight_update import SharedMemWeightSyncScheme

  return MultiSyncCollector(
    worker_env_factories(env_kwargs, num_worlds, seed, num_collectors),
    actor,
    frames_per_batch=frames_per_batch,
    total_frames=total_frames,
    # One (worlds, time) batch, as the single-process collector gives.
    cat_results=0,
    use_buffers=True,
    num_sub_threads=1,
    trust_policy=True,
    auto_register_policy_transforms=False,
    # Workers keep their own copy of the weights, refreshed only by
    # update_policy_weights_(): never a mix of two versions mid-step.
    weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
  )


def train(config, run_dir, run=None, init_from=None):
  """Runs PPO on a `PPOConfig`; returns the final checkpoint payload (also written to run_dir).

  run: a `RunConfig` (default: its defaults), the budget and where the run collects. Its
  backend "local" steps the batched env in this process (no Ray needed); "multiprocess"
  in `run.collectors` worker processes on this machine (`make_multiprocess_collector`);
  "ray" runs `run.ray_collectors` TorchRL `RayCollector` workers on the Ray cluster at
  `run.ray_address` (a new local instance when None), each with its share of the worlds.
  Its update_threads default to `run.threads`, or every core this process may use.

  init_from: a checkpoint payload (e.g. a shipped template) to start from instead of
  random weights; its samples and hours count towards this run's (the cost of a
  template is the whole of its training).

  config.overlap: collect the next batch while the update runs (`OverlappedCollection`).
  config.env.init_from_states > 0: start that fraction of the episodes from rollouts of
  the shipped templates of `config.init_state_sources` (default: every other motion).
  """
  if not isinstance(config, PPOConfig):
    raise TypeError(f"config must be a PPOConfig; got {type(config).__name__}")
  run = RunConfig() if run is None else run
  motion = motions.get(config.motion)
  config = _completed_config(config, motion)
  torch.manual_seed(config.seed)
  np.random.seed(config.seed)
  # The motion itself travels to worker processes, which have not seen a user's registration.
  env_kwargs = {"motion": motion, "config": config.env}
  metadata = {"motion_hash": checkpoint.motion_hash(motion), "character": motion.character}
  extra = {} if config.motion in motions.MOTIONS else {"motion_clip": motions.clip_arrays(motion)}
  setup_started = time.time()
  if config.env.init_from_states > 0.0:
    env_kwargs["init_states"], metadata["init_state_templates"] = _entry_states(config, run)
  setup_seconds = time.time() - setup_started
  actor, critic, normalizer = networks.make_networks(
    config.observation_size,
    action_size=characters.get(motion.character).num_joints,
    hidden=config.hidden,
    activation=config.activation,
  )
  if run.backend not in BACKENDS:
    raise ValueError(f"backend must be one of {BACKENDS}; got {run.backend!r}")
  if run.collection not in COLLECTIONS:
    raise ValueError(f"collection must be one of {COLLECTIONS}; got {run.collection!r}")
  if run.collection != "lean" and run.backend != "local":
    raise ValueError(
      f"collection={run.collection!r} is for the local backend; the {run.backend} backend's "
      "workers collect with TorchRL's collectors"
    )
  if config.overlap and run.backend != "local":
    raise ValueError("overlap (collection beside the update) is for the local backend")
  # Overlapped, the collector acts with its own copy, which the update does not touch.
  collect_actor = copy.deepcopy(actor) if config.overlap else actor
  make_collector = _collector_factory(config, run, env_kwargs, actor, collect_actor)
  update_threads = run.update_threads or run.threads or utils.available_cores()
  return optimize(
    config,
    run_dir,
    actor,
    critic,
    normalizer,
    make_collector,
    dataclasses.replace(run, update_threads=update_threads),
    name=config.motion,
    metadata=metadata,
    extra_payload=extra,
    init_from=init_from,
    setup_seconds=setup_seconds,
    collect_policy=collect_actor if config.overlap else None,
  )


def _completed_config(config, motion):
  """`config` with what the run derives rather than chooses: the default entry-state
  sources (every other motion of the character) and the character's observation size."""
  if config.env.init_from_states > 0.0 and config.init_state_sources is None:
    others = tuple(m for m in motions.names(motion.character) if m != config.motion)
    config = config.replace(init_state_sources=others)
  # Recorded, not chosen: the observation size of the motion's character.
  return config.replace(observation_size=observations.layout(motion.character).size)


def _entry_states(config, run):
  """(states, templates used): rollouts of the shipped templates of
  `config.init_state_sources`, for the episodes that start in another motion's states."""
  # Imported here: only runs that start from other templates' states need them.
  from tmt_dmc.templates import entry_states

  return entry_states.template_states(
    list(config.init_state_sources),
    per_motion=config.init_state_rows,
    seed=config.seed,
    num_worlds=config.num_worlds,
    num_threads=run.threads,
    templates_dir=run.init_state_templates_dir,
  )


def _collector_factory(config, run, env_kwargs, actor, collect_actor):
  """`optimize`'s make_collector(seed, frames_per_batch, remaining) for `run.backend`.
  Workers of the ray and multiprocess backends get `actor` (their own copies, refreshed by
  the update); the local collector acts with `collect_actor`."""

  def make_collector(seed, frames_per_batch, remaining):
    worlds = config.num_worlds
    if run.backend == "ray":
      return make_ray_collector(
        actor,
        env_kwargs,
        worlds,
        seed,
        frames_per_batch,
        remaining,
        run.ray_address,
        run.ray_collectors,
      )
    if run.backend == "multiprocess":
      return make_multiprocess_collector(
        actor, env_kwargs, worlds, seed, frames_per_batch, remaining, run.collectors
      )
    return template_collector(
      env_kwargs, worlds, seed, run, collect_actor, frames_per_batch, remaining
    )

  return make_collector


def template_collector(env_kwargs, num_worlds, seed, run, actor, frames_per_batch, total_frames):
  """The collector of a local template run (`run.collection`): the `LeanCollector`, its
  pipelined halves (seeds seed and seed + 1000, as the multiprocess workers'), or TorchRL's
  `Collector` (`local_collector`), which gives the lean one's batches."""
  threads = run.threads or utils.available_cores()
  if run.collection == "pipelined":
    if num_worlds % 2:
      raise ValueError(f"collection=pipelined splits the worlds in two; got {num_worlds}")
    envs = [
      BatchedQuadrupedEnv(num_worlds // 2, seed=seed + 1000 * k, num_threads=threads, **env_kwargs)
      for k in range(2)
    ]
    return LeanCollector(envs, actor, frames_per_batch, total_frames)
  env = BatchedQuadrupedEnv(num_worlds, seed=seed, num_threads=threads, **env_kwargs)
  if run.collection == "lean":
    return LeanCollector(env, actor, frames_per_batch, total_frames)
  return local_collector(env, actor, frames_per_batch, total_frames)


def local_collector(env, actor, frames_per_batch, total_frames):
  """TorchRL's single-process `Collector` as every local PPO run here builds it (the policy
  is a plain TensorDict module: trusted, no transforms to register)."""
  return Collector(
    env,
    actor,
    frames_per_batch=frames_per_batch,
    total_frames=total_frames,
    trust_policy=True,
    auto_register_policy_transforms=False,
  )


def _policy_scale(actor):
  """The mean state-independent action scale of `actor` (NaN if it has none)."""
  for module in actor.modules():
    if hasattr(module, "state_independent_scale"):
      return module.state_independent_scale.exp().mean().item()
  return float("nan")


# The largest weight `_decouple` gives one sample (as V-trace truncates its ratios).
MAX_DECOUPLED_WEIGHT = 2.0


def _decouple(actor, batch):
  """Decoupled PPO (Hilton et al. 2021) for a batch collected by an older policy.

  PPO's clip is taken against the current (proximal) policy, so the update starts at a
  ratio of 1 as in the synchronous loop; the off-policy correction moves into the
  advantage, weighted by π_now(a|s) / π_collect(a|s) (truncated). Without it, a batch one
  update old starts with many ratios outside the clip range, which then give no gradient.
  """
  proximal = actor.get_dist(batch.select("observation")).log_prob(batch["action"])
  behaviour = batch["action_log_prob"]
  weight = (proximal - behaviour).exp().clamp(max=MAX_DECOUPLED_WEIGHT)
  advantages = batch["advantage"]
  advantages = (advantages - advantages.mean()) / advantages.std().clamp_min(1e-8)
  batch["advantage"] = advantages * weight.reshape(advantages.shape)
  batch["action_log_prob"] = proximal.reshape(behaviour.shape)
  return batch


class OverlappedCollection:
  """Collects batch k+1 in a thread while the main thread updates on batch k.

  Beyond the paper's (and TorchRL's single-process) loop: on a small machine the update
  and the collection each leave cores idle (the policy, rewards and observations run in
  one Python thread between the physics threads' steps), so running them side by side
  fills them. The price is a fixed policy lag: batch k+1 is collected with the weights of
  the update on batch k-1, corrected for as decoupled PPO does (`_decouple`). The
  schedule is fixed (the thread waits for those weights), so a seeded run replays exactly.
  """

  def __init__(self, collector, policy):
    self._collector = collector
    self._policy = policy
    self._batches = queue.Queue(maxsize=1)
    self._weights = queue.Queue()
    self._stop = threading.Event()
    self._thread = threading.Thread(target=self._run, name="collection", daemon=True)
    self._thread.start()

  def _put(self, item):
    while not self._stop.is_set():
      try:
        self._batches.put(item, timeout=0.1)
        return True
      except queue.Full:
        pass
    return False

  def _run(self):
    # Interaction types are process-wide by default: without a mode of its own, this
    # thread would act deterministically whenever the loss (which sets one for its
    # forward) runs in the main thread. The collector's own setting then stays here.
    with set_interaction_type(None, thread_local=True):
      self._collect()

  def _collect(self):
    try:
      batches = iter(self._collector)
      collected = 0
      while not self._stop.is_set():
        if collected >= 2:  # batch k+1 waits for the update on batch k-1
          weights = None
          while weights is None and not self._stop.is_set():
            try:
              weights = self._weights.get(timeout=0.1)
            except queue.Empty:
              pass
          if weights is None:
            return
          self._policy.load_state_dict(weights)
        try:
          batch = next(batches)
        except StopIteration:
          self._put(None)
          return
        collected += 1
        if not self._put(batch):
          return
    except BaseException as error:  # noqa: BLE001 - re-raised in the main thread
      self._put(error)

  def send_weights(self, module):
    """Hands the weights of `module` (after an update) to the next collection."""
    self._weights.put({k: v.detach().clone() for k, v in module.state_dict().items()})

  def __iter__(self):
    while True:
      item = self._batches.get()
      if item is None:
        return
      if isinstance(item, BaseException):
        raise item
      yield item

  def shutdown(self):
    self._stop.set()
    self._thread.join()
    self._collector.shutdown()


def _stored_config(config, stored, where):
  """A checkpoint's `config` dict as `config` is given: a template's through
  `PPOConfig.from_dict` (older checkpoints lack the settings added since), a baseline's
  dict as it is."""
  if isinstance(config, PPOConfig):
    return PPOConfig.from_dict(stored, where=where).to_dict()
  return dict(stored)


def optimize(
  config,
  run_dir,
  actor,
  critic,
  normalizer,
  make_collector,
  run,
  name="ppo",
  metadata=None,
  init_from=None,
  setup_seconds=0.0,
  collect_policy=None,
  extra_payload=None,
):
  """The PPO loop itself, for any actor, critic and collector (templates and baselines).

  make_collector(seed, frames_per_batch, remaining_frames) builds the TorchRL collector
  once the run knows where it starts (a resumed run collects with a new seed). config: a
  `PPOConfig`, or a baseline's dict config with the `PPO_KEYS` settings; it is stored in
  the checkpoint (as a dict), whose `metadata` gets `samples`, `wall_hours` and the extra
  `metadata` given. run: a `RunConfig` (total_frames, max_hours, resume,
  checkpoint_every, progress; update_threads, the torch threads for the update, default
  the caller's). setup_seconds: time the caller spent preparing this run (e.g. entry
  states), counted in its wall hours. collect_policy: a copy of `actor` that the
  collector built by make_collector acts with; given, collection overlaps the update
  (`OverlappedCollection`). Returns the final checkpoint payload (also in
  run_dir/checkpoint.pt).
  """
  # From here on `config` is the dict the checkpoint stores; `given` what the caller passed.
  given, config = config, config.to_dict() if isinstance(config, PPOConfig) else dict(config)
  missing = [key for key in PPO_KEYS if key not in config]
  if missing:
    raise ValueError(f"optimize: the config lacks the PPO settings {missing}")
  learner = _make_learner(config, actor, critic, normalizer, overlap=collect_policy is not None)
  state = _RunState(
    checkpoint_path=os.path.join(run_dir, "checkpoint.pt"),
    metadata=dict(metadata or {}),
    extra_payload=extra_payload or {},
  )
  if init_from is not None and not run.resume:
    _warm_start(learner, state, given, init_from)
  if run.resume:
    _restore(learner, state, given)
  state.wall_seconds += float(setup_seconds)
  collector, buffer = _start_collection(learner, state, run, make_collector, collect_policy)
  os.makedirs(run_dir, exist_ok=True)
  loggers = [
    CSVLogger(exp_name=name, log_dir=run_dir),
    TensorboardLogger(exp_name=name, log_dir=run_dir),
  ]
  label = run.label or f"train {name}"
  _iterate(learner, state, run, collector, buffer, loggers, collect_policy, label)
  final = _payload(learner, state)
  checkpoint.save(state.checkpoint_path, final)
  logging.info("trained %s: %d samples in %.2f h", name, state.frames, state.wall_seconds / 3600)
  return final


@dataclasses.dataclass
class _Learner:
  """What a PPO update changes and how: the networks, the loss, the advantage estimator
  and the optimizer, with the checkpoint's dict `config`."""

  config: dict
  actor: torch.nn.Module
  critic: torch.nn.Module
  normalizer: torch.nn.Module
  loss_module: ClipPPOLoss
  advantage: GAE
  optimizer: torch.optim.Optimizer
  overlap: bool  # collection runs beside the update (`OverlappedCollection`)


@dataclasses.dataclass
class _RunState:
  """Where a run stands, and what its checkpoints carry besides the weights."""

  checkpoint_path: str
  metadata: dict
  extra_payload: dict
  frames: int = 0
  iteration: int = 0
  wall_seconds: float = 0.0


def _make_learner(config, actor, critic, normalizer, overlap):
  """The clipped PPO loss, GAE and Adam of `config` (a dict with the `PPO_KEYS`)."""
  if overlap and config["entropy_coef"] > 0.0:
    # TanhNormal's entropy is estimated by sampling torch's global generator, which the
    # collection thread draws its actions from: the run would not replay under a seed.
    raise ValueError("overlapped collection needs entropy_coef=0")
  loss_module = ClipPPOLoss(
    actor_network=actor,
    critic_network=critic,
    clip_epsilon=config["clip_epsilon"],
    loss_critic_type="l2",
    entropy_coeff=config["entropy_coef"],
    critic_coeff=0.5,
    # Overlapped, advantages are normalized over the batch before their weighting.
    normalize_advantage=not overlap,
    # Off when unused, so that the loss draws nothing from torch's global generator.
    entropy_bonus=not overlap or config["entropy_coef"] > 0.0,
  )
  advantage = GAE(
    gamma=config["gamma"], lmbda=config["lmbda"], value_network=critic, average_gae=False
  )
  optimizer = torch.optim.Adam(loss_module.parameters(), lr=config["learning_rate"], eps=1e-5)
  return _Learner(config, actor, critic, normalizer, loss_module, advantage, optimizer, overlap)


def _warm_start(learner, state, given, init_from):
  """Starts from the weights of the checkpoint payload `init_from`, whose samples and
  hours count as this run's; its networks must have this run's shapes."""
  config = learner.config
  start = _stored_config(given, init_from["config"], "init_from")
  for key in ("observation_size", "hidden", "activation", "action_scale"):
    if start.get(key) != config.get(key):
      raise ValueError(
        f"init_from: the checkpoint has {key}={start.get(key)!r}, this run {config.get(key)!r}"
      )
  learner.actor.load_state_dict(init_from["actor"])
  learner.critic.load_state_dict(init_from["critic"])
  state.frames = int(init_from["metadata"]["samples"])
  state.wall_seconds = float(init_from["metadata"]["wall_hours"]) * 3600.0
  state.metadata["warm_start"] = {
    key: init_from["metadata"].get(key) for key in ("samples", "wall_hours", "code_version")
  }


def _restore(learner, state, given):
  """Continues the run of the checkpoint at `state.checkpoint_path`: its weights, its
  optimizer, its count of frames, iterations and hours, and torch's generator. A
  checkpoint trained with other settings, or on another reference of its motion, is
  refused, naming them."""
  path = state.checkpoint_path
  if not os.path.exists(path):
    raise FileNotFoundError(f"--resume: no checkpoint at {path}")
  saved = checkpoint.load(path)
  config = learner.config
  stored = _stored_config(given, saved["config"], path)
  if stored != config:
    differing = sorted(k for k in config.keys() | stored.keys() if stored.get(k) != config.get(k))
    raise ValueError(f"--resume: {path} was trained with other settings: {differing}")
  if "motion_hash" in state.metadata:
    checkpoint.check_same_reference(saved, state.metadata["motion_hash"], path)
  learner.actor.load_state_dict(saved["actor"])
  learner.critic.load_state_dict(saved["critic"])
  learner.optimizer.load_state_dict(saved["optimizer"])
  state.frames, state.iteration = saved["metadata"]["samples"], saved["iteration"]
  state.wall_seconds = saved["metadata"]["wall_hours"] * 3600.0
  torch.set_rng_state(saved["torch_rng"])


def _start_collection(learner, state, run, make_collector, collect_policy):
  """(collector, replay buffer) of one batch, for the frames the run has left."""
  config = learner.config
  frames_per_batch = config["num_worlds"] * config["steps_per_batch"]
  remaining = max(frames_per_batch, run.total_frames - state.frames)
  seed = config["seed"] + state.iteration  # a resumed run does not replay the same episodes
  if learner.overlap:
    collect_policy.load_state_dict(learner.actor.state_dict())
  collector = make_collector(seed, frames_per_batch, remaining)
  buffer = ReplayBuffer(
    storage=LazyTensorStorage(frames_per_batch),
    sampler=SamplerWithoutReplacement(),
    batch_size=config["minibatch"],
    # Overlapped, the collection thread draws actions from torch's global generator.
    generator=torch.Generator().manual_seed(seed) if learner.overlap else None,
  )
  return collector, buffer


def _payload(learner, state):
  """The checkpoint of the run as it stands (with the optimizer and torch's generator,
  to resume from)."""
  frames, wall_seconds = state.frames, state.wall_seconds
  out_metadata = {
    "samples": frames,
    "wall_hours": wall_seconds / 3600.0,
    "samples_per_hour": frames / max(wall_seconds, 1e-9) * 3600.0,
    "code_version": utils.code_version(),
    "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    **state.metadata,
  }
  out = {
    "config": learner.config,
    "actor": learner.actor.state_dict(),
    "critic": learner.critic.state_dict(),
    "metadata": out_metadata,
    "iteration": state.iteration,
    **state.extra_payload,
  }
  out.update(optimizer=learner.optimizer.state_dict(), torch_rng=torch.get_rng_state())
  return out


def _iterate(learner, state, run, collector, buffer, loggers, collect_policy, label):
  """Collects and updates, batch by batch, logging each iteration and checkpointing every
  `run.checkpoint_every`, until the frames or the hours are spent (the bar's total: where
  the first of the two is expected to stop the run)."""
  overlap = learner.overlap
  bar = progress.BudgetBar(
    label,
    run.total_frames,
    run.max_hours * 3600.0,
    spent_frames=state.frames,
    spent_seconds=state.wall_seconds,
    disable=not run.progress,
  )
  started = time.time() - state.wall_seconds
  timings = {}
  # Whole iterations (logging and checkpoints included) of late, to keep within the budget.
  recent_iterations = collections.deque(maxlen=10)
  iteration_end = time.time()
  tick = time.time()
  collect_threads = torch.get_num_threads()
  update_threads = run.update_threads or collect_threads
  batches = collector
  if overlap:  # one torch thread pool serves both threads: set it once, before either runs
    torch.set_num_threads(update_threads)
    batches = OverlappedCollection(collector, collect_policy)
  for batch in batches:
    timings["collect"] = time.time() - tick
    tick = time.time()
    # The update is plain torch on an idle machine (the physics threads wait): all cores.
    # The collection keeps its own count, so that its policy calls stay off the cores
    # the physics threads use.
    if not overlap:
      torch.set_num_threads(update_threads)
    batch, losses = _update(learner, buffer, batch, state.frames / max(run.total_frames, 1))
    if overlap:
      batches.send_weights(learner.actor)
    else:
      collector.update_policy_weights_()
      torch.set_num_threads(collect_threads)
    timings["update"] = time.time() - tick

    state.frames += batch.numel()
    state.iteration += 1
    state.wall_seconds = time.time() - started
    metrics = _metrics(learner.actor, batch, losses, state, timings)
    for logger in loggers:
      for key, value in metrics.items():
        logger.log_scalar(key, value, step=state.frames)
    postfix = {
      "reward": f"{metrics['reward_per_step']:.3f}",
      "falls": f"{metrics['fall_rate']:.4f}",
    }
    bar.update(batch.numel(), postfix)
    if state.iteration % run.checkpoint_every == 0:
      checkpoint.save(state.checkpoint_path, _payload(learner, state))
    _save_snapshots(learner, state, run.snapshots, batch.numel())
    # Stop before an iteration that would end past the budget, so a run never overruns it:
    # the slowest of the last ten, since one iteration can run longer than the one before.
    recent_iterations.append(time.time() - iteration_end)
    iteration_end = time.time()
    out_of_time = iteration_end - started + max(recent_iterations) > run.max_hours * 3600.0
    if state.frames >= run.total_frames or out_of_time:
      break
    tick = time.time()
  bar.close()
  batches.shutdown()
  torch.set_num_threads(collect_threads)


def snapshot_path(run_dir, samples):
  """Where a run keeps its checkpoint as it was on passing `samples` (`RunConfig.snapshots`)."""
  return os.path.join(run_dir, f"snapshot_{int(samples)}.pt")


def _save_snapshots(learner, state, snapshots, batch_frames):
  """Saves the snapshot of every point in `snapshots` that this iteration's batch passed."""
  passed = [p for p in snapshots if state.frames - batch_frames < p <= state.frames]
  run_dir = os.path.dirname(state.checkpoint_path)
  for samples in passed:
    path = snapshot_path(run_dir, samples)
    if not os.path.exists(path):
      checkpoint.save(path, _payload(learner, state))


def _update(learner, buffer, batch, fraction):
  """One PPO update on a collected batch: its advantages, then `epochs` passes over its
  minibatches at a learning rate annealed to 0.1x as `fraction` of the frames is spent.
  Returns the batch (with its advantages) and the minibatches' losses."""
  config, optimizer = learner.config, learner.optimizer
  learner.normalizer.update(batch["observation"])
  with torch.no_grad():
    batch = learner.advantage(batch)
    if learner.overlap:
      batch = _decouple(learner.actor, batch)
  buffer.extend(batch.reshape(-1))
  fraction = min(1.0, fraction)
  for group in optimizer.param_groups:
    group["lr"] = config["learning_rate"] * (1.0 - 0.9 * fraction)
  losses = []
  for _ in range(config["epochs"]):
    for minibatch in buffer:
      loss = learner.loss_module(minibatch)
      total = loss["loss_objective"] + loss["loss_critic"] + loss.get("loss_entropy", 0.0)
      optimizer.zero_grad()
      total.backward()
      torch.nn.utils.clip_grad_norm_(learner.loss_module.parameters(), 1.0)
      optimizer.step()
      losses.append(loss.detach().select("loss_objective", "loss_critic"))
  return batch, losses


def _metrics(actor, batch, losses, state, timings):
  """The scalars logged after an iteration."""
  return {
    "reward_per_step": batch["next", "reward"].mean().item(),
    "fall_rate": batch["next", "terminated"].float().mean().item(),
    "episode_end_rate": batch["next", "done"].float().mean().item(),
    "loss_objective": torch.stack([x["loss_objective"] for x in losses]).mean().item(),
    "loss_critic": torch.stack([x["loss_critic"] for x in losses]).mean().item(),
    "action_scale": _policy_scale(actor),
    "samples_per_hour": state.frames / state.wall_seconds * 3600.0,
    "time_collect_s": timings["collect"],
    "time_update_s": timings["update"],
  }
