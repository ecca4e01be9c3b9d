r"""Throughput of the batched engine, side by side with its limit and the naive path.

All figures are physics steps per second (one control frame is 5 physics steps of 5 ms):
  (a) limit:   raw `mujoco.rollout` of our walker on a Floor, N worlds on all threads,
               no observations, rewards or policy: the most the batched engine can reach.
  (b) batched: `tmt_dmc.sim.BatchedQuadrupedEnv` with a 2x256 MLP policy in the loop.
  (c) naive:   one Composer env (Floor + GoToTarget) through `ComposerEnvWrapper` and
               TorchRL's `Collector`, with the same MLP policy.
It also compares our walker's raw physics cost with dm_control suite's `quadruped`.

The default `--workload=ratios` gives the engine, training and population as ratios of
the limit at 64 and 256 worlds (`benchmarks/ratios.py`); `--workload=env` the rates above
at one `--num_worlds`, `--workload=tensor` the population's.

Usage:
  python -m benchmarks.throughput --json_out=benchmarks/results/throughput_ratios.json
  python -m benchmarks.throughput --workload=env --seconds=3 --json_out=out/throughput.json
"""

import os

# Before torch and numpy start their thread pools: one OpenMP thread unless the caller
# chose otherwise (the physics threads are the ones under test).
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import time

import mujoco
import numpy as np
import torch
from absl import app, flags
from dm_control import composer, mjcf, suite
from dm_control.locomotion.arenas import floors
from dm_control.locomotion.tasks import go_to_target
from mujoco import rollout
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MLP

from tmt_dmc import characters, utils
from tmt_dmc.sim.composer_wrapper import ComposerEnvWrapper

FLAGS = flags.FLAGS

PHYSICS_TIMESTEP = 0.005
CONTROL_TIMESTEP = 0.025
PHYSICS_STEPS_PER_FRAME = round(CONTROL_TIMESTEP / PHYSICS_TIMESTEP)
HIDDEN_SIZES = (256, 256)
# Transition samples simulated together: `tmt_dmc.tensor.build`'s default.
POPULATION_WORLDS = 256
CHARACTER = characters.get("quadruped")
# Simulated seconds before timing: lets the suite quadruped land after its reset drop,
# so both models are timed in steady contact with the ground.
SETTLE_SECONDS = 1.0
MJ_STEP_CHUNK = 200  # physics steps between clock reads in the single-thread loop
NAIVE_FRAMES_PER_BATCH = 64
NAIVE_TIMED_RESETS = 5
BATCHED_FRAMES_PER_WORLD = 32  # a training batch's steps per world
REPLAY_FRAMES = 40  # control steps of (b) recorded for the workload replay
FULL_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS

# name: (comparison, bound). The acceptance targets.
TARGETS = {
  "ratio_batched_to_limit": (">=", 0.75),
  "ratio_batched_to_naive": (">=", 15.0),
  "ratio_suite_to_walker": ("<=", 1.5),
}


# ---- timing ---------------------------------------------------------------------------


def _rate(call, work_per_call, seconds):
  """Work per second of `call()`, timed for about `seconds` after one warm-up call."""
  call()
  calls = 0
  start = time.perf_counter()
  while True:
    call()
    calls += 1
    elapsed = time.perf_counter() - start
    if elapsed >= seconds:
      return calls * work_per_call / elapsed


def _get_state(model, data):
  state = np.empty(mujoco.mj_stateSize(model, FULL_PHYSICS))
  mujoco.mj_getState(model, data, state, FULL_PHYSICS)
  return state


def _settle(model, data, seconds=SETTLE_SECONDS):
  for _ in range(round(seconds / model.opt.timestep)):
    mujoco.mj_step(model, data)


# ---- the two models -------------------------------------------------------------------


def walker_model(character=CHARACTER):
  """A character's walker (the dog by default) standing on a Floor: (MjModel, settled
  MjData) with ctrl = its standing pose."""
  arena = floors.Floor()
  walker = character.walker()
  frame = arena.add_free_entity(walker)
  physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
  physics.model.opt.timestep = PHYSICS_TIMESTEP  # the control stack's timestep
  physics.bind(frame.freejoint).qpos = (0, 0, character.standing_height, 1, 0, 0, 0)
  pose = character.nominal_pose()
  physics.bind(walker.observable_joints).qpos = pose
  physics.bind(walker.actuators).ctrl = pose
  model = physics.model.ptr
  data = mujoco.MjData(model)
  mujoco.mj_setState(model, data, _get_state(model, physics.data.ptr), FULL_PHYSICS)
  data.ctrl[:] = physics.data.ctrl
  mujoco.mj_forward(model, data)
  _settle(model, data)
  return model, data


def suite_quadruped_model():
  """dm_control suite's quadruped (walk) after a reset: (MjModel, settled MjData), ctrl 0."""
  physics = suite.load("quadruped", "walk", task_kwargs={"random": 0}).physics
  model = physics.model.ptr
  data = mujoco.MjData(model)
  mujoco.mj_setState(model, data, _get_state(model, physics.data.ptr), FULL_PHYSICS)
  data.ctrl[:] = 0.0
  mujoco.mj_forward(model, data)
  _settle(model, data)
  return model, data


# ---- raw physics ----------------------------------------------------------------------


def measure_mj_step(model, data, seconds):
  """Single-thread `mj_step` loop, physics steps/s."""

  def step_chunk():
    for _ in range(MJ_STEP_CHUNK):
      mujoco.mj_step(model, data)

  return _rate(step_chunk, MJ_STEP_CHUNK, seconds)


def measure_rollout(model, data, num_worlds, threads, seconds, nstep=PHYSICS_STEPS_PER_FRAME):
  """`mujoco.rollout` of `num_worlds` copies of `data`'s state on `threads` threads.

  Each call advances every world `nstep` steps (one control frame) and the next call
  starts from where the last one ended, as a batched env would. Physics steps/s.
  """
  nstate = mujoco.mj_stateSize(model, FULL_PHYSICS)
  initial_state = np.tile(_get_state(model, data), (num_worlds, 1))
  control = np.ascontiguousarray(np.broadcast_to(data.ctrl, (num_worlds, nstep, model.nu)))
  state = np.empty((num_worlds, nstep, nstate))
  sensordata = np.empty((num_worlds, nstep, model.nsensordata))
  models = [model] * num_worlds
  # One MjData per pool thread; 0 threads runs on the calling thread, without a pool.
  nthread = threads if threads > 1 else 0
  datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]
  with rollout.Rollout(nthread=nthread) as pool:

    def step_frame():
      # skip_checks: arrays are preallocated at their exact shapes, as an engine would.
      pool.rollout(
        models,
        datas,
        initial_state,
        control,
        nstep=nstep,
        state=state,
        sensordata=sensordata,
        skip_checks=True,
      )
      np.copyto(initial_state, state[:, -1])

    return _rate(step_frame, num_worlds * nstep, seconds)


# ---- policy and collectors ------------------------------------------------------------


class MlpPolicyNet(nn.Module):
  """A 2x256 MLP over the concatenated observations, tanh output scaled into [low, high]."""

  def __init__(self, in_features, low, high, batch_dims, hidden_sizes=HIDDEN_SIZES):
    super().__init__()
    self.batch_dims = batch_dims
    self.mlp = MLP(
      in_features=in_features,
      out_features=low.numel(),
      num_cells=list(hidden_sizes),
      activation_class=nn.ELU,
    )
    self.register_buffer("offset", (high + low) / 2)
    self.register_buffer("scale", (high - low) / 2)

  def forward(self, *observations):
    features = torch.cat(
      [obs.flatten(self.batch_dims).to(self.offset.dtype) for obs in observations], dim=-1
    )
    return self.offset + self.scale * torch.tanh(self.mlp(features))


def make_mlp_policy(env, seed=0, zero=False):
  """The benchmark's policy for `env`: reads every floating observation, writes "action";
  `zero`: the same network's work with an action of 0 (the reference's own PD targets)."""
  torch.manual_seed(seed)
  batch_dims = len(env.batch_size)
  specs = env.observation_spec
  keys = [key for key, spec in specs.items(True, True) if spec.dtype.is_floating_point]
  in_features = sum(int(np.prod(specs[key].shape[batch_dims:])) for key in keys)
  action_dim = env.action_spec.shape[-1]
  # The bounds are per-world copies in a batched env: keep one row.
  low = env.action_spec.space.low.reshape(-1, action_dim)[0].float()
  high = env.action_spec.space.high.reshape(-1, action_dim)[0].float()
  net = MlpPolicyNet(in_features, low, high, batch_dims).requires_grad_(False)
  if zero:
    net.offset.zero_()
    net.scale.zero_()
  return TensorDictModule(net, in_keys=keys, out_keys=["action"])


def measure_collector(env, policy, frames_per_batch, seconds, collector=None, stats=None):
  """Frames/s, finished episodes and frames of a TorchRL `Collector` over `env` with
  `policy` (or of `collector`, any iterable of batches with a `shutdown()`). A
  `LeanCollector`'s share of the time in physics and waiting for it goes into `stats`."""
  if collector is None:
    collector = Collector(
      env,
      policy,
      frames_per_batch=frames_per_batch,
      total_frames=-1,
      # A feed-forward policy needs no InitTracker; torchrl 0.15 warns about it otherwise.
      auto_register_policy_transforms=False,
    )
  try:
    batches = iter(collector)
    next(batches)  # warm-up
    frames = episodes = 0
    physics = getattr(collector, "physics_seconds", 0.0)
    wait = getattr(collector, "wait_seconds", 0.0)
    start = time.perf_counter()
    for batch in batches:
      frames += batch.numel()
      episodes += int(batch["next", "done"].sum())
      elapsed = time.perf_counter() - start
      if elapsed >= seconds:
        if stats is not None and hasattr(collector, "physics_seconds"):
          stats["physics_share"] = (collector.physics_seconds - physics) / elapsed
          stats["wait_share"] = (collector.wait_seconds - wait) / elapsed
          stats["physics_frames_per_s"] = frames / (collector.physics_seconds - physics)
        return frames / elapsed, episodes, frames
  finally:
    collector.shutdown()


def make_naive_env(seed=0):
  """The naive path's env: our walker on a Floor with GoToTarget, one Composer world."""
  walker = CHARACTER.walker()
  task = go_to_target.GoToTarget(
    walker=walker,
    arena=floors.Floor(),
    physics_timestep=PHYSICS_TIMESTEP,
    control_timestep=CONTROL_TIMESTEP,
  )
  env = composer.Environment(task, random_state=seed, strip_singleton_obs_buffer_dim=True)
  return ComposerEnvWrapper(env, dtype=torch.float32)


def measure_naive(seconds):
  """(c): ComposerEnvWrapper + Collector + MLP policy, in physics steps/s."""
  env = make_naive_env()
  frames_per_s, episodes, frames = measure_collector(
    env, make_mlp_policy(env), NAIVE_FRAMES_PER_BATCH, seconds
  )
  # Composer recompiles the MJCF at every reset (GoToTarget moves its target in the MJCF),
  # and an untrained policy falls within a few frames: record what a reset costs.
  composer_env = env._env
  start = time.perf_counter()
  for _ in range(NAIVE_TIMED_RESETS):
    composer_env.reset()
  reset_seconds = (time.perf_counter() - start) / NAIVE_TIMED_RESETS
  env.close()
  return {
    "naive_frames_per_s": frames_per_s,
    "naive_steps_per_s": frames_per_s * PHYSICS_STEPS_PER_FRAME,
    "naive_mean_episode_frames": frames / max(episodes, 1),
    "naive_composer_reset_ms": 1e3 * reset_seconds,
  }


# ---------------------------------------------------------------------------------------
# (b) BATCHED ENGINE: the lead fills this in once `tmt_dmc.sim.BatchedQuadrupedEnv` lands.
# ---------------------------------------------------------------------------------------
def record_workload(env, policy, frames):
  """(state, ctrl) before each of `frames` control steps of `env` under `policy`."""
  recorded = []
  step = env.physics.step

  def recording_step(ctrl, xfrc_applied=None):
    recorded.append((env.physics.state.copy(), ctrl.copy()))
    return step(ctrl, xfrc_applied)

  env.physics.step = recording_step
  try:
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
      for _ in range(frames):
        _, td = env.step_and_maybe_reset(policy(td))
  finally:
    env.physics.step = step
  return recorded


def measure_replay(model, recorded, threads, seconds, nstep=PHYSICS_STEPS_PER_FRAME):
  """`mujoco.rollout` alone over the batched env's own recorded states and controls.

  The same physics work as (b) (the same gaits, contacts and falls), with nothing else:
  the limit for this workload, beside (a)'s standing-still limit.
  """
  num_worlds = recorded[0][0].shape[0]
  nstate = recorded[0][0].shape[1]
  controls = [np.ascontiguousarray(np.repeat(c[:, None], nstep, axis=1)) for _, c in recorded]
  state = np.empty((num_worlds, nstep, nstate))
  sensordata = np.empty((num_worlds, nstep, model.nsensordata))
  models = [model] * num_worlds
  nthread = threads if threads > 1 else 0
  datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]
  position = [0]
  with rollout.Rollout(nthread=nthread) as pool:

    def step_frame():
      i = position[0] % len(recorded)
      position[0] += 1
      pool.rollout(
        models,
        datas,
        recorded[i][0],
        controls[i],
        nstep=nstep,
        state=state,
        sensordata=sensordata,
        skip_checks=True,
      )

    return _rate(step_frame, num_worlds * nstep, seconds)


def benchmark_policy(env, kind="untrained"):
  """The policy in (b)'s loop: "untrained", the benchmark's MLP (falls within about 15
  frames, so resets weigh in), or "template", the shipped trot template's actor sampling
  as it does in training (episodes of 400 steps: the engine as training and population
  use it), or "reference", the untrained MLP's work with a zero residual action (the
  reference's PD targets, which hold any character's stand)."""
  if kind == "untrained":
    return make_mlp_policy(env)
  if kind == "reference":
    return make_mlp_policy(env, zero=True)
  if kind == "template":
    from tmt_dmc import templates

    return templates.load("trot").actor
  raise ValueError(f"policy is 'untrained', 'template' or 'reference', got {kind!r}")


def measure_batched(
  num_worlds, threads, seconds, policy_kind="untrained", env_config=None, limit=None, motion="trot"
):
  """(b): `BatchedQuadrupedEnv` + the same MLP policy, in physics steps/s, collected three
  ways: TorchRL's `Collector`, the `LeanCollector` (the same batches without TorchRL's
  per-step machinery) and the lean one pipelined (two halves, one's physics stepping while
  the other's policy, rewards and observations run). `policy_kind`: `benchmark_policy`;
  `env_config`: the env's `EnvConfig` (default: unpushed imitation); `motion`: the one the
  worlds imitate (its character's walker).

  `limit`: a function measuring the physics limit, called right before each of the four
  measurements (`<path>_limit_steps_per_s`), so that each ratio has a limit of its own
  moment. Also replays the physics work it did, alone (`workload_limit_steps_per_s`). While the
  batched env is missing or broken, records `batched_steps_per_s: None` and the error,
  so the rest of the benchmark still runs.
  """
  try:
    from tmt_dmc import sim
    from tmt_dmc.sim.collection import LeanCollector

    def make_env(worlds, seed):
      return sim.BatchedQuadrupedEnv(worlds, motion, env_config, num_threads=threads, seed=seed)

    limits = {}

    def before(path):
      if limit is not None:
        limits[f"{path}_limit_steps_per_s"] = limit()

    env = make_env(num_worlds, 0)
    policy = benchmark_policy(env, policy_kind)
    frames_per_batch = num_worlds * BATCHED_FRAMES_PER_WORLD
    before("batched")
    frames_per_s, episodes, frames = measure_collector(env, policy, frames_per_batch, seconds)
    steps_per_frame = env.physics_steps_per_frame
    lean_stats, pipelined_stats = {}, {}
    before("lean")
    lean = measure_collector(
      env,
      policy,
      frames_per_batch,
      seconds,
      LeanCollector(env, policy, frames_per_batch),
      lean_stats,
    )
    pipelined = None
    if num_worlds >= 2 and num_worlds % 2 == 0:
      halves = [make_env(num_worlds // 2, seed) for seed in (0, 1000)]
      collector = LeanCollector(halves, policy, frames_per_batch)
      before("pipelined")
      pipelined = measure_collector(
        None, policy, frames_per_batch, seconds, collector, pipelined_stats
      )[0]
      for half in halves:
        half.close()
    recorded = record_workload(env, policy, REPLAY_FRAMES)
    before("workload")
    workload_limit = measure_replay(env.model, recorded, threads, seconds)
    env.close()
  except Exception as error:  # reported in the results and the table, not hidden
    return {"batched_steps_per_s": None, "batched_error": f"{type(error).__name__}: {error}"}
  return {
    "batched_frames_per_s": frames_per_s,
    "batched_steps_per_s": frames_per_s * steps_per_frame,
    "batched_mean_episode_frames": frames / max(episodes, 1),
    "lean_steps_per_s": lean[0] * steps_per_frame,
    "pipelined_steps_per_s": None if pipelined is None else pipelined * steps_per_frame,
    # Where the lean loops' time goes: in physics.step (and, pipelined, how much of it the
    # main thread waited for), and how fast the physics ran inside the loop.
    "lean_time": lean_stats,
    "pipelined_time": pipelined_stats,
    "workload_limit_steps_per_s": workload_limit,
    **limits,
  }


# ---- report ---------------------------------------------------------------------------


def _ratio(numerator, denominator):
  if numerator is None or denominator is None or denominator <= 0:
    return None
  return numerator / denominator


class Population:
  """Tensor population in physics steps/s, with the shipped templates.

  Each `measure()` simulates a round of chunks of the default grid's transition
  samples through population's own local runner (`population.LocalWorkers`: one chunk
  per worker thread, warm-up, switch, horizon), counting every physics step of every world.
  Templates and the steady-state statistics are built once, outside the timing.
  """

  def __init__(self, vocabulary, num_worlds, threads, seed=0):
    from tmt_dmc import templates as template_library
    from tmt_dmc.tensor import population, transitions
    from tmt_dmc.tensor.transition_tensor import TransitionTensor

    self.templates = {name: template_library.load(name) for name in vocabulary}
    steady = transitions.steady_state(self.templates, vocabulary, num_worlds=16, seconds=2.5)
    grid = TransitionTensor.empty(vocabulary, 24, 24, 4)
    self.chunks = population.sample_chunks(grid, num_worlds, seed)
    self.settings = {
      "num_worlds": num_worlds,
      "seed": seed,
      "warmup_s": 1.0,
      "horizon_s": 5.0,
      "steady": steady,
      "vocabulary": tuple(vocabulary),
      "source_phases": grid.source_phases,
      "destination_phases": grid.destination_phases,
    }
    self.periods = np.array([self.templates[name].period for name in vocabulary])
    self.next_chunk = 0
    self.workers = population.LocalWorkers(vocabulary, num_worlds, seed, threads)

  def measure(self):
    """(physics steps/s, samples/s) over one chunk per core."""
    todo = list(range(self.next_chunk, self.next_chunk + self.workers.workers))
    self.next_chunk = todo[-1] + 1
    start = time.perf_counter()
    for _ in self.workers.run(self.templates, self.chunks, todo, self.settings):
      pass
    elapsed = time.perf_counter() - start
    dt = CONTROL_TIMESTEP
    steps = samples = 0
    for k in todo:
      chunk = np.resize(self.chunks[k], (self.settings["num_worlds"], 5))
      warmup = int(np.ceil(max(1.0, 2.0 * self.periods[chunk[:, 0]].max()) / dt))
      steps += (warmup + int(round(self.settings["horizon_s"] / dt))) * len(chunk)
      samples += len(self.chunks[k])
    return steps * PHYSICS_STEPS_PER_FRAME / elapsed, samples / elapsed

  def close(self):
    self.workers.close()


def run_tensor_benchmark(
  seconds, threads, num_worlds, rounds=3, vocabulary=("trot", "canter", "jump")
):
  """`--workload=tensor`: population throughput beside raw rollout on the same cores.

  The two alternate for `rounds` rounds (limit, then one population batch) and each
  round gives a ratio; the reported ratio is the median round's. On a shared machine a
  neighbour's burst then spoils one round, not the figure.
  """
  walker = walker_model()
  population = Population(vocabulary, num_worlds, threads)
  limits, rates, samples = [], [], []
  try:
    for _ in range(rounds):
      limits.append(measure_rollout(*walker, num_worlds, threads, seconds))
      rate, sample_rate = population.measure()
      rates.append(rate)
      samples.append(sample_rate)
  finally:
    population.close()
  ratios = [rate / limit for rate, limit in zip(rates, limits, strict=True)]
  median = int(np.argsort(ratios)[len(ratios) // 2])
  results = {
    "limit_steps_per_s": limits[median],
    "population_steps_per_s": rates[median],
    "population_samples_per_s": samples[median],
    "population_vocabulary": list(vocabulary),
    "ratio_population_to_limit": ratios[median],
    "rounds": {
      "limit_steps_per_s": limits,
      "population_steps_per_s": rates,
      "ratio_population_to_limit": ratios,
    },
  }
  results["targets"] = {"ratio_population_to_limit": ">= 0.7"}
  results["config"] = {
    "threads": threads,
    "num_worlds": num_worlds,
    "workload": "tensor",
    "seconds": seconds,
    "rounds": rounds,
  }
  results["machine"] = utils.machine_info()
  return results


def run_benchmark(
  seconds=5.0, threads=None, num_worlds=None, workload="env", include_naive=True, rounds=3
):
  """Runs every measurement and returns the results as a JSON-ready dict."""
  if workload == "tensor":
    torch.set_num_threads(1)
    return run_tensor_benchmark(
      seconds, threads or utils.available_cores(), num_worlds or POPULATION_WORLDS, rounds=rounds
    )
  num_worlds = num_worlds or 64
  if workload != "env":
    raise app.UsageError(f"Unknown --workload={workload!r}.")
  threads = threads or utils.available_cores()
  if seconds <= 0 or num_worlds < 1 or threads < 1:
    raise app.UsageError("--seconds, --num_worlds and --threads must be positive.")
  torch.set_num_threads(1)  # the policy's matmuls must not compete with physics threads

  walker = walker_model()
  suite_quadruped = suite_quadruped_model()
  results = {
    "limit_steps_per_s": measure_rollout(*walker, num_worlds, threads, seconds),
    "walker_raw_steps_per_s": measure_mj_step(*walker, seconds),
    "suite_quadruped_raw_steps_per_s": measure_mj_step(*suite_quadruped, seconds),
    "suite_quadruped_rollout_steps_per_s": measure_rollout(
      *suite_quadruped, num_worlds, threads, seconds
    ),
  }
  results["walker_rollout_steps_per_s"] = results["limit_steps_per_s"]
  results.update(measure_batched(num_worlds, threads, seconds))
  if include_naive:
    results.update(measure_naive(seconds))
  else:
    results["naive_steps_per_s"] = None

  results["ratio_batched_to_limit"] = _ratio(
    results["batched_steps_per_s"], results["limit_steps_per_s"]
  )
  results["ratio_batched_to_workload_limit"] = _ratio(
    results["batched_steps_per_s"], results.get("workload_limit_steps_per_s")
  )
  for path in ("lean", "pipelined"):
    rate = results.get(f"{path}_steps_per_s")
    results[f"ratio_{path}_to_limit"] = _ratio(rate, results["limit_steps_per_s"])
    results[f"ratio_{path}_to_workload_limit"] = _ratio(
      rate, results.get("workload_limit_steps_per_s")
    )
  results["ratio_batched_to_naive"] = _ratio(
    results["batched_steps_per_s"], results["naive_steps_per_s"]
  )
  # > 1 means our walker's physics is slower than the suite quadruped's.
  results["ratio_suite_to_walker"] = _ratio(
    results["suite_quadruped_raw_steps_per_s"], results["walker_raw_steps_per_s"]
  )
  results["ratio_suite_to_walker_rollout"] = _ratio(
    results["suite_quadruped_rollout_steps_per_s"], results["walker_rollout_steps_per_s"]
  )
  results["targets"] = {name: f"{op} {bound}" for name, (op, bound) in TARGETS.items()}
  results["config"] = {
    "seconds": seconds,
    "threads": threads,
    "num_worlds": num_worlds,
    "workload": workload,
    "include_naive": include_naive,
    "physics_timestep": PHYSICS_TIMESTEP,
    "physics_steps_per_frame": PHYSICS_STEPS_PER_FRAME,
    "policy": f"MLP {'x'.join(map(str, HIDDEN_SIZES))}, tanh output",
  }
  results["machine"] = utils.machine_info()
  return results


def _verdict(name, value):
  if value is None:
    return "n/a"
  op, bound = TARGETS[name]
  passed = value >= bound if op == ">=" else value <= bound
  return "PASS" if passed else "FAIL"


def format_table(results):
  """The results as a readable table."""
  config = results["config"]

  def steps(key):
    value = results.get(key)
    return "n/a" if value is None else f"{value:,.0f}"

  worlds, threads = config["num_worlds"], config["threads"]
  rows = [
    (f"(a) limit: mujoco.rollout, {worlds} worlds, {threads} threads", "limit_steps_per_s"),
    ("(b) batched: BatchedQuadrupedEnv + MLP (Collector)", "batched_steps_per_s"),
    ("(b) batched, LeanCollector", "lean_steps_per_s"),
    ("(b) batched, LeanCollector pipelined (two halves)", "pipelined_steps_per_s"),
    ("(a') limit of (b)'s own workload: its physics replayed alone", "workload_limit_steps_per_s"),
    ("(c) naive: ComposerEnvWrapper + MLP (Collector)", "naive_steps_per_s"),
    ("raw mj_step, 1 thread: our walker", "walker_raw_steps_per_s"),
    ("raw mj_step, 1 thread: suite quadruped", "suite_quadruped_raw_steps_per_s"),
    (f"mujoco.rollout, {threads} threads: suite quadruped", "suite_quadruped_rollout_steps_per_s"),
  ]
  lines = [
    f"Throughput in physics steps/s (1 frame = {config['physics_steps_per_frame']} steps), "
    f"{config['seconds']:g} s per measurement",
    f"machine: {results['machine']['cpu_model']}, {results['machine']['cpu_count']} CPUs",
    "",
  ]
  lines += [f"  {label:<58} {steps(key):>14}" for label, key in rows]
  if results.get("batched_error"):
    lines.append(f"  (b) unavailable: {results['batched_error']}")
  if results.get("naive_mean_episode_frames") is not None:
    lines.append(
      f"  (c) mean episode: {results['naive_mean_episode_frames']:.1f} frames; "
      f"Composer reset: {results['naive_composer_reset_ms']:.1f} ms"
    )
  if results.get("batched_mean_episode_frames") is not None:
    lines.append(f"  (b) mean episode: {results['batched_mean_episode_frames']:.1f} frames")
  lines += ["", "  ratio                        value    target"]
  for name, label in (
    ("ratio_batched_to_limit", "b/a"),
    ("ratio_batched_to_naive", "b/c"),
    ("ratio_suite_to_walker", "suite/walker, 1 thread"),
  ):
    value = results[name]
    shown = "n/a" if value is None else f"{value:.3g}"
    op, bound = TARGETS[name]
    lines.append(f"  {name:<26} {shown:>7}    {op} {bound:<6} {_verdict(name, value):<5} ({label})")
  workload_ratio = results.get("ratio_batched_to_workload_limit")
  if workload_ratio is not None:
    lines.append(f"  ratio_batched_to_workload_limit {workload_ratio:.3g}  (b/a': overhead alone)")
  for path in ("lean", "pipelined"):
    to_limit = results.get(f"ratio_{path}_to_limit")
    to_workload = results.get(f"ratio_{path}_to_workload_limit")
    if to_limit is not None:
      lines.append(
        f"  ratio_{path}_to_limit {to_limit:.3g} (target >= 0.75), "
        f"to workload limit {to_workload:.3g} (target >= 0.85)"
      )
  rollout_ratio = results["ratio_suite_to_walker_rollout"]
  lines.append(f"  ratio_suite_to_walker_rollout {rollout_ratio:.3g}    (suite/walker, rollout)")
  return "\n".join(lines)


def main(argv):
  if len(argv) > 1:
    raise app.UsageError(f"Unexpected arguments: {argv[1:]}")
  if FLAGS.workload == "ratios":
    from benchmarks import ratios

    results = ratios.run(
      FLAGS.seconds, FLAGS.threads, FLAGS.worlds, FLAGS.train_seconds, FLAGS.rounds
    )
    print(ratios.format_table(results))
    if FLAGS.json_out:
      utils.write_json(FLAGS.json_out, results)
      print(f"\nwrote {FLAGS.json_out}")
    return
  if FLAGS.workload == "characters":
    from benchmarks import character_ratios

    results = character_ratios.run(
      FLAGS.seconds, FLAGS.threads, FLAGS.num_worlds or 64, FLAGS.rounds
    )
    print(character_ratios.format_table(results))
    if FLAGS.json_out:
      utils.write_json(FLAGS.json_out, results)
      print(f"\nwrote {FLAGS.json_out}")
    return
  results = run_benchmark(
    seconds=FLAGS.seconds,
    threads=FLAGS.threads,
    num_worlds=FLAGS.num_worlds,
    workload=FLAGS.workload,
    include_naive=FLAGS.include_naive,
    rounds=FLAGS.rounds,
  )
  if FLAGS.workload == "tensor":
    print(json.dumps(results, indent=2))
  else:
    print(format_table(results))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, results)
    print(f"\nwrote {FLAGS.json_out}")


def define_flags():
  """The program's flags: defined only when it runs, so that other programs (the
  training benchmark) can import its measurements without a clash of flag names."""
  flags.DEFINE_string("json_out", None, "Where to write the results as JSON (optional).")
  flags.DEFINE_float("seconds", 5.0, "Wall-clock seconds per measurement.")
  flags.DEFINE_integer(
    "threads", None, "Physics threads. Defaults to the cores this process may use."
  )
  flags.DEFINE_integer(
    "num_worlds",
    None,
    "Worlds stepped together (limit and batched). Default: 64, or for --workload=tensor "
    "population's own default batch (256).",
  )
  flags.DEFINE_integer("rounds", 3, "Alternating limit/population rounds (ratios, tensor).")
  flags.DEFINE_enum(
    "workload",
    "ratios",
    ["ratios", "env", "tensor", "characters"],
    "ratios: every ratio to the physics limit at each --worlds (benchmarks/ratios.py); env: "
    "the engine's rates at --num_worlds; tensor: the population's; characters: the biped "
    "beside the dog, raw physics and the engine's ratio (benchmarks/character_ratios.py).",
  )
  flags.DEFINE_list("worlds", ["64", "256"], "--workload=ratios: the worlds counts.")
  flags.DEFINE_float("train_seconds", 30.0, "--workload=ratios: seconds of PPO per collection.")
  flags.DEFINE_bool("include_naive", True, "Also measure the naive Composer + Collector path.")


if __name__ == "__main__":
  define_flags()
  app.run(main)
