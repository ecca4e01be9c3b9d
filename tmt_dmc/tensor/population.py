"""Populating the transition tensor: every ordered pair, every (phi, omega) cell, R times.

Samples are enumerated once, shuffled with the seed, and cut into chunks of
`num_worlds`; each chunk is simulated batched (`transitions.simulate`) with a random
generator seeded by (seed, chunk), and the tensor is saved atomically after every chunk.
A run killed at any moment resumes from its last finished chunk, and since every chunk
is simulated exactly as it would have been, the result is the same as an uninterrupted
run, bit for bit.

A sample's draws come from its chunk's generator, so the result depends on the templates,
the grid, the seed and `num_worlds` (which cuts the chunks), and on the protocol
(`warmup_s`, `horizon_s`, `source_jitter`, `steady_speed_bins`): the tensor's metadata
records them, and a resume with any of them changed is refused, naming it.
"""

import concurrent.futures
import dataclasses
import itertools
import os
import queue
import time
import typing

import numpy as np
import torch

from tmt_dmc import motions, progress, utils
from tmt_dmc.sim.env import CONTROL_TIMESTEP, directive_range
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import storage, transitions
from tmt_dmc.tensor.quality import ACCURACY_KEY
from tmt_dmc.tensor.transition_tensor import TransitionTensor


def sample_chunks(tensor, num_worlds, seed):
  """The off-diagonal samples (m, i, n, j, r) in a seeded order, cut into chunks."""
  count = len(tensor.vocabulary)
  mask = np.ones(tensor.shape, dtype=bool)
  mask[np.arange(count), :, np.arange(count)] = False
  samples = np.stack(np.nonzero(mask), axis=1)
  order = np.random.default_rng(seed).permutation(len(samples))
  samples = samples[order]
  return [samples[k : k + num_worlds] for k in range(0, len(samples), num_worlds)]


@dataclasses.dataclass(frozen=True)
class PopulationConfig:
  """How a transition tensor is populated. The grid, seed and source jitter are recorded in
  the tensor, and a resumed file must match them; the rest says where and how the chunks
  are simulated, which does not change the tensor, bit for bit."""

  source_cells: int = 24
  """Source phase cells φ."""
  destination_cells: int = 24
  """Destination phase cells ω."""
  repetitions: int = 4
  """Samples per (phi, omega) cell."""
  seed: int = 0
  """Seed."""
  num_worlds: int = 256
  """Samples simulated together."""
  warmup_s: float = 1.0
  """Seconds the source template plays before the switch."""
  horizon_s: float = 5.0
  """Seconds the destination template is scored after the switch."""
  steady_speed_bins: int = transitions.STEADY_SPEED_BINS
  """Measure each destination's 'stable' thresholds in this many bins of its speed range."""
  steady_worlds: int = transitions.STEADY_WORLDS
  """Worlds measuring each destination's steady state (its effort per cycle and 'stable'
  thresholds): fewer make a quicker, noisier normaliser."""
  source_jitter: bool = False
  """Beyond the paper: switch anywhere in each source cell (where the controller's switches
  land), not at its grid phase."""
  resume: bool = True
  """Continue a partly built file instead of starting over."""
  backend: typing.Literal["local", "ray"] = "local"
  """Where to simulate: here (local), or on a Ray cluster (ray)."""
  num_threads: int | None = dataclasses.field(default=None, metadata={"flag": "threads"})
  """Physics threads (default: every core this process may use, `utils.available_cores`)."""
  workers: int | None = None
  """--backend=local: chunks simulated at once, on threads (default: one per core)."""
  ray_address: str | None = dataclasses.field(default=None, metadata={"flag": "address"})
  """--backend=ray: the cluster's address (default: start one)."""
  max_chunks: int | None = dataclasses.field(default=None, metadata={"flag": None})
  """Stop after simulating this many chunks (None: until done), as a kill would."""
  progress: bool = dataclasses.field(default=True, metadata={"flag": None})
  """Show a progress bar."""


def populate(templates, vocabulary, config=None, path=None, _fail_once=None):
  """Fills (or resumes filling) a `TransitionTensor`; returns it, saved at `path` if given.

  config: a `PopulationConfig` (default: its defaults). Its backend "local" simulates the
  chunks here, `workers` chunks at a time (default: one per core), each worker thread with
  its own worlds on num_threads // workers physics threads; "ray" sends each chunk (a
  shard: samples of several pairs and phase cells) to the Ray cluster at `ray_address` (a
  new local instance when None), where a shard whose worker dies is retried. Both give the
  same tensor, bit for bit. `_fail_once` (tests only) names a file whose absence makes the
  first Ray worker to see it die mid-shard. source_jitter (beyond the paper): each sample
  switches at a source phase drawn uniformly from its cell, where the controller's
  control-step switches land, instead of at the cell's grid phase (`tensor.resampling`).
  """
  config = PopulationConfig() if config is None else config
  if not isinstance(config, PopulationConfig):
    raise TypeError(f"config must be a PopulationConfig; got {type(config).__name__}")
  vocabulary = tuple(vocabulary)
  missing = [name for name in vocabulary if name not in templates]
  if missing:
    raise ValueError(f"no template for {missing}; templates given: {sorted(templates)}")
  utils.check_count("num_worlds", config.num_worlds)
  hashes = storage.template_hashes(templates, vocabulary)
  started = time.time()
  if path and config.resume and os.path.exists(path):
    tensor = _resumed(path, hashes, config)
  else:
    tensor = _empty(templates, vocabulary, hashes, config)
  return _fill(tensor, templates, vocabulary, config, path, started, _fail_once)


def _resumed(path, hashes, config):
  """The partly built tensor at `path`, checked to be of `config`'s settings (grid, seed,
  jitter, worlds, warm-up, horizon, speed bins, steady worlds): `ResumeRefused` names any
  that differs."""
  try:
    tensor = storage.load(path, expected_templates=hashes)
  except ValueError as error:
    raise ResumeRefused(str(error)) from error
  check_resume(
    tensor,
    path,
    grid=(config.source_cells, config.destination_cells, config.repetitions),
    seed=config.seed,
    source_jitter=bool(config.source_jitter),
    num_worlds=config.num_worlds,
    warmup_s=config.warmup_s,
    horizon_s=config.horizon_s,
    steady_speed_bins=config.steady_speed_bins,
    steady_worlds=config.steady_worlds,
  )
  return tensor


def _empty(templates, vocabulary, hashes, config):
  """A new tensor of `config`'s grid, with the destinations' steady-state statistics."""
  dt = CONTROL_TIMESTEP
  steady = transitions.steady_state(
    templates,
    vocabulary,
    num_worlds=config.steady_worlds,
    seed=config.seed,
    num_threads=config.num_threads,
    speed_bins=config.steady_speed_bins,
  )
  return TransitionTensor.empty(
    vocabulary,
    config.source_cells,
    config.destination_cells,
    config.repetitions,
    metadata={
      "templates": hashes,
      "character": templates[vocabulary[0]].character.name,
      "seed": config.seed,
      "source_jitter": bool(config.source_jitter),
      "code_version": utils.code_version(),
      # Per destination: effort normalizer and what "stable" means for it.
      "steady_state": steady,
      "warmup_s": config.warmup_s,
      "horizon_s": config.horizon_s,
      "num_worlds": config.num_worlds,
      "steady_speed_bins": config.steady_speed_bins,
      "steady_worlds": config.steady_worlds,
      # What `accuracy` holds: each sample's mean control reward over its first stable
      # cycle, and that window's steps per destination, so that the paper's sum
      # (`quality(alpha="sum")`) is the mean times it.
      ACCURACY_KEY: {
        "stored": "mean",
        "window_steps": {
          name: int(transitions.stable_window_steps(motions.get(name).period, dt))
          for name in vocabulary
        },
      },
    },
  )


def _fill(tensor, templates, vocabulary, config, path, started, fail_once, plan=None):
  """Simulates the chunks of `tensor` not filled yet, saving after each; returns it.

  plan (an extension's, `tensor.growth`): `chunks`, the samples to simulate, cut (default:
  every off-diagonal sample, `sample_chunks`); `stream`, integers that follow the seed in
  each chunk's generator keys (default none: `[seed, chunk]`); `ledger`, a dict of the
  tensor's metadata whose `population_wall_s` counts this run's seconds too.
  """
  plan = plan or {}
  num_worlds, seed = config.num_worlds, config.seed
  steady = tensor.metadata["steady_state"]
  # Wall-clock seconds spent populating, summed over resumed runs: the tensor's cost.
  spent_before = float(tensor.metadata.get("population_wall_s", 0.0))
  ledger = plan.get("ledger")
  ledger_before = float(ledger.get("population_wall_s", 0.0)) if ledger is not None else 0.0
  chunks = plan.get("chunks")
  if chunks is None:
    chunks = sample_chunks(tensor, num_worlds, seed)
  todo = [k for k, chunk in enumerate(chunks) if not tensor.filled[tuple(chunk.T)].all()]
  if config.max_chunks is not None:
    todo = todo[: config.max_chunks]
  # The total is what this run will do (--max_chunks cuts it), on top of what is done.
  done = sum(1 for chunk in chunks if tensor.filled[tuple(chunk.T)].all())
  bar = progress.bar(
    total=done + len(todo),
    initial=done,
    unit="chunk",
    label=f"populating {'+'.join(vocabulary)}",
    counts=f"chunks of {num_worlds} transitions",
    disable=not config.progress,
  )

  def record(k, outcome):
    chunk = chunks[k]
    count = len(chunk)
    m, i, n, j, r = chunk.T
    tensor.set_samples(
      m,
      n,
      i,
      j,
      r,
      alive=outcome["alive"][:count],
      diverged=outcome["diverged"][:count],
      duration=outcome["duration"][:count],
      effort=outcome["effort"][:count],
      accuracy=outcome["accuracy"][:count],
      speed=outcome["speed"][:count],
    )
    elapsed = time.time() - started
    tensor.metadata["population_wall_s"] = spent_before + elapsed
    if ledger is not None:
      ledger["population_wall_s"] = ledger_before + elapsed
    if path:
      storage.save(tensor, path)
    bar.update(1)

  settings = {
    "num_worlds": num_worlds,
    "seed": seed,
    "warmup_s": config.warmup_s,
    "horizon_s": config.horizon_s,
    "steady": steady,
    "vocabulary": vocabulary,
    "source_phases": tensor.source_phases,
    "destination_phases": tensor.destination_phases,
    "source_jitter": bool(config.source_jitter),
    "stream": [int(v) for v in plan.get("stream", ())],
  }
  outcomes = _outcomes(templates, chunks, todo, settings, config, fail_once)
  try:
    for k, outcome in outcomes:
      record(k, outcome)
  finally:
    outcomes.close()  # the workers stop now, also when a record fails
    bar.close()
  return tensor


def _outcomes(templates, chunks, todo, settings, config, fail_once):
  """(k, outcome) of every chunk index in `todo`, as `config.backend` simulates them."""
  if config.backend == "local":
    workers = config.workers or config.num_threads or utils.available_cores()
    workers = min(workers, max(len(todo), 1))
    local = LocalWorkers(
      settings["vocabulary"],
      settings["num_worlds"],
      settings["seed"],
      config.num_threads,
      workers,
    )
    try:
      yield from local.run(templates, chunks, todo, settings)
    finally:
      local.close()
  elif config.backend == "ray":
    from tmt_dmc.tensor import ray_backend  # noqa: PLC0415 - Ray is optional

    yield from ray_backend.run_chunks(
      templates, chunks, todo, settings, config.ray_address, fail_once=fail_once
    )
  else:
    raise ValueError(f"backend must be 'local' or 'ray'; got {config.backend!r}")


# What a tensor file built before a setting was recorded was built with (the default of
# its time), and the tensor.build flag that sets each setting.
RECORDED_BEFORE = {"source_jitter": False, "num_worlds": 256, "steady_worlds": 64}
FLAGS_OF = {
  "grid": "--cells/--repetitions",
  "seed": "--seed",
  "source_jitter": "--source_jitter",
  "num_worlds": "--num_worlds",
  "steady_speed_bins": "--steady_speed_bins",
  "steady_worlds": "--steady_worlds",
}


class ResumeRefused(ValueError):
  """The file to resume holds a tensor this run cannot continue (other settings, other
  templates, unreadable): the message says which and what to do."""


def _recorded_speed_bins(tensor):
  """The steady_speed_bins a tensor was built with: recorded, or read from the speed bins
  its steady state measured (none for a moving motion: 1); None where it cannot tell."""
  if "steady_speed_bins" in tensor.metadata:
    return tensor.metadata["steady_speed_bins"]
  steady = tensor.metadata.get("steady_state") or {}
  edges = [len(v["speed_edges"]) - 1 for v in steady.values() if "speed_edges" in v]
  if edges:
    return edges[0]
  moving = [name for name in tensor.vocabulary if directive_range(motions.get(name))[1][0] > 0]
  return 1 if moving else None


def check_resume(tensor, path, **asked):
  """Raises ValueError naming every setting (and its tensor.build flag) that differs
  between the partly built `tensor` at `path` and this run's `asked` ones: resumed with
  another, the remaining chunks would be cut or simulated otherwise than the finished ones,
  a tensor matching no clean build. A file that predates a setting's record is taken to
  have the default of its time (`RECORDED_BEFORE`), and the message says so."""
  recorded = {
    "grid": (tensor.source_cells, tensor.destination_cells, tensor.repetitions),
    "seed": tensor.metadata.get("seed"),
    "steady_speed_bins": _recorded_speed_bins(tensor),
  }
  guessed = set()
  for name in asked:
    if name in recorded:
      continue
    if name in tensor.metadata:
      recorded[name] = tensor.metadata[name]
    else:
      recorded[name] = RECORDED_BEFORE.get(name)
      guessed.add(name)
  differing = []
  for name, value in asked.items():
    if recorded[name] is None or not _differs(recorded[name], value):
      continue  # None: not recorded and no default known, so nothing to hold it to
    flag = f" ({FLAGS_OF[name]})" if name in FLAGS_OF else ""
    note = " (not recorded: the default when it was built)" if name in guessed else ""
    differing.append(f"{name}{flag}: the file's {recorded[name]!r}{note}, asked {value!r}")
  if differing:
    raise ResumeRefused(
      f"{path}: cannot resume with other settings than it was started with: "
      f"{'; '.join(differing)}. Pass the same settings, or start over with --noresume "
      "(or another --out)"
    )


def _differs(recorded, asked):
  if isinstance(asked, tuple):
    return tuple(recorded) != asked
  if isinstance(asked, float) or isinstance(recorded, float):
    return float(recorded) != float(asked)
  return recorded != asked


class LocalWorkers:
  """Worker threads that simulate chunks, each stepping its own worlds.

  MuJoCo's rollout and torch's kernels release the GIL, so while one worker is in
  Python bookkeeping or a policy call, the other's physics keeps its core busy; with
  all cores on one batch's physics, every policy call would leave all but one idle. A
  chunk's outcome does not depend on the worker or the order (its generator is seeded
  by the chunk, its worlds reset), so the tensor is the same for any number of workers.
  """

  def __init__(self, vocabulary, num_worlds, seed=0, num_threads=None, workers=None):
    cores = num_threads or utils.available_cores()
    self.workers = max(1, workers or cores)
    self._free = queue.SimpleQueue()
    for _ in range(self.workers):
      self._free.put(
        SwitchingWorlds(
          vocabulary, num_worlds, num_threads=max(1, cores // self.workers), seed=seed
        )
      )

  def run(self, templates, chunks, todo, settings):
    """Yields (k, outcome) for the chunks `todo`, in the order they finish."""

    def simulate(k):
      worlds = self._free.get()
      try:
        return k, simulate_chunk(worlds, templates, chunks[k], k, settings)
      finally:
        self._free.put(worlds)

    threads = torch.get_num_threads()
    # One torch thread everywhere, so that a chunk's policy arithmetic (and so its
    # outcomes) is the same on any backend and machine.
    torch.set_num_threads(1)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=self.workers)
    remaining = iter(todo)
    pending = {pool.submit(simulate, k) for k in itertools.islice(remaining, self.workers)}
    try:
      while pending:
        done, pending = concurrent.futures.wait(
          pending, return_when=concurrent.futures.FIRST_COMPLETED
        )
        for future in done:
          yield future.result()
          pending.update(pool.submit(simulate, k) for k in itertools.islice(remaining, 1))
    finally:
      # On an error or a kill, chunks in flight are lost; every recorded one is saved.
      for future in pending:
        future.cancel()
      pool.shutdown(wait=True)
      torch.set_num_threads(threads)

  def close(self):
    for _ in range(self.workers):
      self._free.get().close()


def simulate_chunk(worlds, templates, chunk, k, settings):
  """The outcomes (a dict of arrays) of chunk `k`, simulated exactly as population does."""
  num_worlds = settings["num_worlds"]
  # One torch thread everywhere, so that a shard's policy arithmetic (and so its
  # outcomes) is the same on any backend and machine.
  threads = torch.get_num_threads()
  if threads != 1:
    torch.set_num_threads(1)
  # The last chunk is padded by repeating samples; the copies are discarded by `record`.
  padded = np.resize(chunk, (num_worlds, 5))
  m, i, n, j, _ = padded.T
  # A build's chunk k draws from [seed, k]; an extension's from [seed, *stream, k].
  key = [settings["seed"], *settings.get("stream", ()), k]
  worlds.rng = np.random.default_rng(key)
  source_phases = settings["source_phases"][i]
  if settings.get("source_jitter"):
    # Anywhere in the source cell (the phases that round to it), as the controller's
    # switch, made at a control step, lands (`tensor.resampling`).
    offsets = np.random.default_rng([*key, 1]).random(num_worlds) - 0.5
    source_phases = (source_phases + offsets / len(settings["source_phases"])) % 1.0
  outcome = transitions.simulate(
    worlds,
    templates,
    m,
    source_phases,
    n,
    settings["destination_phases"][j],
    settings["steady"],
    warmup_s=settings["warmup_s"],
    horizon_s=settings["horizon_s"],
  )
  if threads != 1:
    torch.set_num_threads(threads)
  return {
    "alive": outcome.alive,
    "diverged": outcome.diverged,
    "duration": outcome.duration,
    "effort": outcome.effort,
    "accuracy": outcome.accuracy,
    "speed": outcome.speed,
  }
