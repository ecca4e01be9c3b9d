"""What the trained baselines share: a TorchRL env of random motion requests, PPO, costs.

The two trained baselines (`motion_imitation`, `gating`) are a *core* (per-world state
that turns a motion request into a reference the worlds follow, the observation the
policy sees, the residual the worlds step, and the reward) plus a policy network. The
same core runs under `RequestEnv` for training and under the evaluation controller
(`PolicyController`), so a policy is evaluated exactly as it was trained. Training is
`tmt_dmc.templates.ppo.optimize`, the templates' own PPO loop, with a wall-clock budget.
"""

import os

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase

from tmt_dmc import characters, motions, utils
from tmt_dmc.sim.env import batched_specs, directive_range
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.templates import checkpoint, ppo
from tmt_dmc.templates.config import PPO_KEYS, PPOConfig, RunConfig

# PPO settings of the baselines: the templates' (`PPOConfig`'s defaults), with episodes and
# requests of their own: 10 s episodes, a new random request 1-3 s after the last
# transition ended, worlds starting in a random motion at a random phase.
_TEMPLATES = PPOConfig().to_dict()
PPO_DEFAULTS = {
  **{key: _TEMPLATES[key] for key in (*PPO_KEYS, "hidden", "action_scale", "max_episode_steps")},
  "request_interval_s": [1.0, 3.0],
  "init_noise": 0.02,
}
FRAMES_PER_HOUR_CAP = 5e7
# Phases at which a reference is compared with a pose to find the nearest one.
MATCH_PHASES = 200


def one_hot(ids, count):
  out = np.zeros((len(ids), count), dtype=np.float32)
  out[np.arange(len(ids)), ids] = 1.0
  return out


def nearest_phase(motion, joint_angles):
  """The phases (n,) of `motion`'s cycle whose joint angles are nearest `joint_angles` (n, J)."""
  phases = np.arange(MATCH_PHASES) / MATCH_PHASES
  table = motion.joint_angles(phases)  # (P, J)
  distance = ((np.asarray(joint_angles)[:, None, :] - table[None]) ** 2).sum(-1)
  return phases[distance.argmin(axis=1)]


def nominal_directive(motion):
  """The middle of a motion's directive range: its nominal speed, no turning."""
  low, high = directive_range(motion)
  return 0.5 * (low + high)


def _total_frames(config, budget_hours, budget_frames):
  """The samples a run anneals over: `budget_frames`, or without it a cap far above this
  machine's throughput (1.3-2e7 samples an hour on 2 cores) so that the hour budget
  binds; the progress bar and the learning rate's annealing count towards it."""
  if budget_frames:
    return int(budget_frames)
  frames_per_batch = config["num_worlds"] * config["steps_per_batch"]
  batches = max(1, int(np.ceil(budget_hours * FRAMES_PER_HOUR_CAP / frames_per_batch)))
  return batches * frames_per_batch


def _check_same_budget(spent, total_frames, path):
  """Refuses a run trained towards another sample budget (the templates' samples changed,
  or other --budget_* flags); runs from before the budget was recorded pass."""
  recorded = spent.get("budget_samples")
  if recorded is not None and int(recorded) != int(total_frames):
    raise ValueError(
      f"{path} was trained towards {int(recorded)} samples, but this step's budget is "
      f"{int(total_frames)} (after a retrained template, the templates' samples change): "
      "remove its folder to train it afresh, or give the budget it was trained with"
    )


def templates_cost(templates, vocabulary):
  """Samples and wall-clock hours of training the templates of `vocabulary` (checkpoints)."""
  return {
    "hours": float(sum(templates[m].metadata["wall_hours"] for m in vocabulary)),
    "samples": int(sum(templates[m].metadata["samples"] for m in vocabulary)),
  }


class StepTracker:
  """Tells, per world, whether the runner stepped it once since the last `record`.

  Evaluation resets worlds behind a controller's back (`reset_to_reference`) and other
  code may switch them; a controller with per-world state starts that world afresh then.
  """

  def __init__(self):
    self.active = None
    self.phase = None

  def classify(self, runner):
    """(stepped, untouched) boolean masks; a world that is neither was reset or switched."""
    if self.active is None or len(self.active) != runner.num_worlds:
      none = np.zeros(runner.num_worlds, dtype=bool)
      return none, none
    same_motion = runner.active == self.active
    advanced = (self.phase + runner.control_timestep / runner.periods[self.active]) % 1.0
    stepped = same_motion & (runner.phase == advanced)
    untouched = same_motion & (runner.phase == self.phase)
    return stepped, untouched

  def record(self, runner):
    self.active = runner.active.copy()
    self.phase = runner.phase.copy()


class PolicyController:
  """A trained baseline as a controller with the `UnifiedController` interface.

  `request(runner, worlds, motion, directive=None)` and `act(runner)` drive any runner
  with the `SwitchingWorlds` interface; `pending` (world -> request) and `rng` are what
  `tmt_dmc.tensor.success.evaluate_pairs` clears and reseeds.
  """

  def __init__(self, core, policy, templates=None, seed=0):
    self.core = core
    self.policy = policy  # observation dict -> (N, J) actions of the policy's own space
    self.templates = templates or {}
    self.rng = np.random.default_rng(seed)
    self.tracker = StepTracker()

  @property
  def pending(self):
    return self.core.pending

  def _sync(self, runner):
    stepped, untouched = self.tracker.classify(runner)
    everyone = np.arange(runner.num_worlds)
    self.core.after_step(runner, everyone[stepped])
    self.core.reset(runner, everyone[~stepped & ~untouched])
    self.tracker.record(runner)

  def request(self, runner, worlds, motion, directive=None):
    if motion not in runner.names:
      raise ValueError(f"unknown motion {motion!r}; this controller has {', '.join(runner.names)}")
    self._sync(runner)
    worlds = np.atleast_1d(np.asarray(worlds, dtype=np.int64))
    destination = runner.names.index(motion)
    if directive is None:
      directives = runner.random_directive(np.full(len(worlds), destination))
    else:
      directives = np.broadcast_to(np.asarray(directive, dtype=np.float64), (len(worlds), 2))
    self.core.request(runner, worlds, destination, directives)
    self.tracker.record(runner)

  @torch.no_grad()
  def act(self, runner):
    self._sync(runner)
    observation = self.core.observe(runner)
    action = self.policy(observation)
    return self.core.world_action(runner, action)


def deterministic_policy(actor):
  """observation dict -> the actor's deterministic action (numpy, float64)."""
  from torchrl.envs.utils import ExplorationType, set_exploration_type

  def policy(observation):
    td = TensorDict(
      {key: torch.from_numpy(value) for key, value in observation.items()},
      batch_size=[len(next(iter(observation.values())))],
    )
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
      return actor(td)["action"].numpy().astype(np.float64)

  return policy


class RequestEnv(EnvBase):
  """N worlds over a vocabulary, each given random motion requests, for PPO on a core.

  Every episode starts in a random motion of the vocabulary at a random phase (reference
  state initialization); `request_interval_s` after a transition has ended (the core is
  not `busy`), the world is asked for another random motion. A fall ends the episode;
  `max_episode_steps` truncates it.
  """

  def __init__(self, core, vocabulary, config, num_worlds, seed=0, num_threads=None):
    super().__init__(device="cpu", batch_size=torch.Size([num_worlds]))
    self.core = core
    self.config = config
    self.num_worlds = num_worlds
    self.worlds = SwitchingWorlds(
      vocabulary,
      num_worlds,
      num_threads=num_threads,
      seed=seed,
      action_scale=config["action_scale"],
    )
    self.episode_steps = np.zeros(num_worlds, dtype=np.int64)
    self.next_request = np.zeros(num_worlds, dtype=np.int64)
    self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = batched_specs(
      num_worlds, core.observation_shapes(), self.worlds.character.num_joints
    )
    self._set_seed(seed)

  def _set_seed(self, seed):
    self.worlds.rng = np.random.default_rng(seed)
    return seed

  def _interval_steps(self, count):
    low, high = self.config["request_interval_s"]
    seconds = self.worlds.rng.uniform(low, high, count)
    return np.round(seconds / self.worlds.control_timestep).astype(np.int64)

  def reset_worlds(self, index):
    if len(index) == 0:
      return
    rng = self.worlds.rng
    count = len(index)
    motion_ids = rng.integers(len(self.worlds.names), size=count)
    self.worlds.reset_to_reference(
      index, motion_ids, rng.random(count), noise=self.config["init_noise"]
    )
    self.episode_steps[index] = 0
    self.next_request[index] = self._interval_steps(count)
    self.core.reset(self.worlds, index)

  def _requests(self):
    """Asks worlds whose wait is over (and whose last transition has ended) for a motion."""
    waiting = ~self.core.busy(self.worlds)
    self.next_request[waiting] -= 1
    due = np.flatnonzero(waiting & (self.next_request <= 0))
    if len(due) == 0:
      return
    count = len(self.worlds.names)
    current = self.core.requested(self.worlds)[due]
    # Any other motion, uniformly.
    destination = (current + self.worlds.rng.integers(1, count, size=len(due))) % count
    for k in range(count):
      chosen = due[destination == k]
      if len(chosen):
        directive = self.worlds.random_directive(np.full(len(chosen), k))
        self.core.request(self.worlds, chosen, k, directive)
    self.next_request[due] = self._interval_steps(len(due))

  def _output(self, reward, terminated, truncated):
    n = self.num_worlds
    observation = self.core.observe(self.worlds)
    out = {key: torch.from_numpy(value) for key, value in observation.items()}
    out.update(
      reward=torch.from_numpy(reward.astype(np.float32)).reshape(n, 1),
      done=torch.from_numpy(terminated | truncated).reshape(n, 1),
      terminated=torch.from_numpy(terminated).reshape(n, 1),
      truncated=torch.from_numpy(truncated).reshape(n, 1),
    )
    return TensorDict(out, batch_size=self.batch_size)

  def _reset(self, tensordict=None, **kwargs):
    if tensordict is not None and "_reset" in tensordict.keys():
      index = np.flatnonzero(tensordict.get("_reset").reshape(self.num_worlds).numpy())
    else:
      index = np.arange(self.num_worlds)
    self.reset_worlds(index)
    none = np.zeros(self.num_worlds, dtype=bool)
    out = self._output(np.zeros(self.num_worlds), none, none)
    out.exclude("reward", inplace=True)
    return out

  def _step(self, tensordict):
    action = tensordict.get("action").detach().numpy().astype(np.float64)
    result = self.worlds.step(self.core.world_action(self.worlds, action))
    self.episode_steps += 1
    self.core.after_step(self.worlds, np.arange(self.num_worlds))
    reward = self.core.reward(self.worlds, result)
    fell = result["fell"]
    reward[fell | result["diverged"]] = 0.0
    truncated = (self.episode_steps >= self.config["max_episode_steps"]) | result["diverged"]
    if np.any(result["diverged"]):
      self.reset_worlds(np.flatnonzero(result["diverged"]))
    self._requests()
    return self._output(reward, fell, truncated)

  def close(self, *, raise_if_closed=True):
    self.worlds.close()
    super().close(raise_if_closed=raise_if_closed)


def train_policy(
  config,
  run_dir,
  make_core,
  make_networks,
  budget_hours,
  budget_frames=None,
  resume=True,
  progress=True,
  threads=None,
  checkpoint_every=10,
  metadata=None,
  label=None,
  snapshots=(),
):
  """PPO on `RequestEnv(make_core())` until `budget_hours` (or `budget_frames`) are spent.

  A checkpoint in `run_dir` trained with the same config continues (resume) or, if it
  already spent the budget, is returned as it is. Returns the checkpoint payload. label:
  the progress bar's stage (default: `train <strategy>`). snapshots: sample counts at which
  copies of the checkpoint are kept (`RunConfig.snapshots`, a budget curve's points).
  """
  path = os.path.join(run_dir, "checkpoint.pt")
  total_frames = _total_frames(config, budget_hours, budget_frames)
  if resume and os.path.exists(path):
    state = checkpoint.load(path)
    if state["config"] != config:
      differing = sorted(k for k in config if state["config"].get(k) != config[k])
      raise ValueError(
        f"{path} was trained with other settings {differing}; remove it or pick another --out"
      )
    spent = state["metadata"]
    _check_same_budget(spent, total_frames, path)
    if spent["wall_hours"] >= budget_hours or spent["samples"] >= total_frames:
      return state
  else:
    resume = False
  # Recorded so that a resume towards another budget (its learning rate annealed over
  # another total) is refused rather than continued.
  metadata = {**(metadata or {}), "budget_samples": total_frames}
  torch.manual_seed(config["seed"])
  np.random.seed(config["seed"])
  actor, critic, normalizer = make_networks(config)

  def make_collector(seed, frames_per_batch, remaining):
    env = RequestEnv(
      make_core(),
      config["vocabulary"],
      config,
      config["num_worlds"],
      seed=seed,
      num_threads=threads or utils.available_cores(),
    )
    return ppo.local_collector(env, actor, frames_per_batch, remaining)

  run = RunConfig(
    total_frames=total_frames,
    max_hours=budget_hours,
    resume=resume,
    checkpoint_every=checkpoint_every,
    progress=progress,
    label=label,
    snapshots=tuple(int(p) for p in snapshots),
  )
  return ppo.optimize(
    config,
    run_dir,
    actor,
    critic,
    normalizer,
    make_collector,
    run,
    name=config["strategy"],
    metadata=metadata,
  )


def check_vocabulary(vocabulary):
  vocabulary = tuple(vocabulary)
  unknown = [m for m in vocabulary if m not in motions.names()]
  if unknown:
    raise ValueError(f"unknown motions {unknown}; valid: {', '.join(motions.names())}")
  if len(vocabulary) < 2 or len(set(vocabulary)) != len(vocabulary):
    raise ValueError(f"a vocabulary needs two or more distinct motions; got {vocabulary}")
  return vocabulary


def character_of(vocabulary):
  """The `Character` of a vocabulary's motions (their first's: a vocabulary has one)."""
  return characters.get(motions.get(vocabulary[0]).character)


def num_joints(config):
  """Joints of the character whose vocabulary `config` names: the policy's action size."""
  return character_of(config["vocabulary"]).num_joints
