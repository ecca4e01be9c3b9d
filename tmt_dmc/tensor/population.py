"""Populating the transition tensor: every ordered pair, every (phi, omega) cell, R times.

Samples are enumerated once, shuffled with the seed, and cut into chunks of
`num_worlds`; each chunk is simulated batched (`transitions.simulate`) with a random
generator seeded by (seed, chunk), and the tensor is saved atomically after every chunk.
A run killed at any moment resumes from its last finished chunk, and since every chunk
is simulated exactly as it would have been, the result is the same as an uninterrupted
run, bit for bit.
"""

import concurrent.futures
import itertools
import os
import queue
import time

import numpy as np
import torch
from tqdm import tqdm

from tmt_dmc import utils
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import storage, transitions
from tmt_dmc.tensor.outcomes import TransitionTensor


def sample_chunks(tensor, num_worlds, seed):
  """The off-diagonal samples (m, i, n, j, r) in a seeded order, cut into chunks."""
  count = len(tensor.vocabulary)
  mask = np.ones(tensor.shape, dtype=bool)
  mask[np.arange(count), :, np.arange(count)] = False
  samples = np.stack(np.nonzero(mask), axis=1)
  order = np.random.default_rng(seed).permutation(len(samples))
  samples = samples[order]
  return [samples[k : k + num_worlds] for k in range(0, len(samples), num_worlds)]


def populate(
  templates,
  vocabulary,
  source_cells=24,
  destination_cells=24,
  repetitions=4,
  seed=0,
  num_worlds=256,
  path=None,
  resume=True,
  progress=True,
  warmup_s=1.0,
  horizon_s=5.0,
  num_threads=None,
  workers=None,
  max_chunks=None,
  backend="local",
  ray_address=None,
  steady_speed_bins=transitions.STEADY_SPEED_BINS,
  source_jitter=False,
  _fail_once=None,
):
  """Fills (or resumes filling) a `TransitionTensor`; returns it, saved at `path` if given.

  backend: "local" simulates the chunks here, `workers` chunks at a time (default: one
  per core), each worker thread with its own worlds on num_threads // workers physics
  threads; "ray" sends each chunk (a shard: samples of several pairs and phase cells)
  to the Ray cluster at `ray_address` (a new local instance when None), where a shard
  whose worker dies is retried. Both give the same tensor, bit for bit. `_fail_once`
  (tests only) names a file whose absence makes the first Ray worker to see it die
  mid-shard. source_jitter (beyond the paper): each sample switches at a source phase drawn
  uniformly from its cell, where the controller's control-step switches land, instead of
  at the cell's grid phase (`tensor.verification`).
  """
  vocabulary = tuple(vocabulary)
  missing = [name for name in vocabulary if name not in templates]
  if missing:
    raise ValueError(f"no template for {missing}; templates given: {sorted(templates)}")
  hashes = storage.template_hashes(templates, vocabulary)
  started = time.time()
  if path and resume and os.path.exists(path):
    tensor = storage.load(path, expected_templates=hashes)
    grid = (tensor.source_cells, tensor.destination_cells, tensor.repetitions)
    jitter = bool(tensor.metadata.get("source_jitter", False))
    if (
      grid != (source_cells, destination_cells, repetitions)
      or tensor.metadata["seed"] != seed
      or jitter != bool(source_jitter)
    ):
      raise ValueError(
        f"{path} holds a tensor of grid {grid}, seed {tensor.metadata['seed']} and source "
        f"jitter {jitter}; asked for {(source_cells, destination_cells, repetitions)}, seed "
        f"{seed} and source jitter {bool(source_jitter)}: delete the file or "
        "pass the same settings"
      )
  else:
    steady = transitions.steady_state(
      templates, vocabulary, seed=seed, num_threads=num_threads, speed_bins=steady_speed_bins
    )
    tensor = TransitionTensor.empty(
      vocabulary,
      source_cells,
      destination_cells,
      repetitions,
      metadata={
        "templates": hashes,
        "seed": seed,
        "source_jitter": bool(source_jitter),
        "code_version": utils.code_version(),
        # Per destination: effort normalizer and what "stable" means for it.
        "steady_state": steady,
        "warmup_s": warmup_s,
        "horizon_s": horizon_s,
        "num_worlds": num_worlds,
      },
    )
  steady = tensor.metadata["steady_state"]
  # Wall-clock seconds spent populating, summed over resumed runs: the tensor's cost.
  spent_before = float(tensor.metadata.get("population_wall_s", 0.0))
  chunks = sample_chunks(tensor, num_worlds, seed)
  todo = [k for k, chunk in enumerate(chunks) if not tensor.filled[tuple(chunk.T)].all()]
  if max_chunks is not None:
    todo = todo[:max_chunks]
  bar = tqdm(
    total=len(chunks),
    initial=len(chunks) - len(todo),
    unit="chunk",
    desc="populating",
    disable=not progress,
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
    tensor.metadata["population_wall_s"] = spent_before + time.time() - started
    if path:
      storage.save(tensor, path)
    bar.update(1)

  settings = {
    "num_worlds": num_worlds,
    "seed": seed,
    "warmup_s": warmup_s,
    "horizon_s": horizon_s,
    "steady": steady,
    "vocabulary": vocabulary,
    "source_phases": tensor.source_phases,
    "destination_phases": tensor.destination_phases,
    "source_jitter": bool(source_jitter),
  }
  try:
    if backend == "local":
      workers = min(workers or num_threads or os.cpu_count() or 1, max(len(todo), 1))
      local = LocalWorkers(vocabulary, num_worlds, seed, num_threads, workers)
      try:
        for k, outcome in local.run(templates, chunks, todo, settings):
          record(k, outcome)
      finally:
        local.close()
    elif backend == "ray":
      from tmt_dmc.tensor import ray_backend

      for k, outcome in ray_backend.run_chunks(
        templates, chunks, todo, settings, ray_address, fail_once=_fail_once
      ):
        record(k, outcome)
    else:
      raise ValueError(f"backend must be 'local' or 'ray'; got {backend!r}")
  finally:
    bar.close()
  return tensor


class LocalWorkers:
  """Worker threads that simulate chunks, each stepping its own worlds.

  MuJoCo's rollout and torch's kernels release the GIL, so while one worker is in
  Python bookkeeping or a policy call, the other's physics keeps its core busy; with
  all cores on one batch's physics, every policy call would leave all but one idle. A
  chunk's outcome does not depend on the worker or the order (its generator is seeded
  by the chunk, its worlds reset), so the tensor is the same for any number of workers.
  """

  def __init__(self, vocabulary, num_worlds, seed=0, num_threads=None, workers=None):
    cores = num_threads or os.cpu_count() or 1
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
  worlds.rng = np.random.default_rng([settings["seed"], k])
  source_phases = settings["source_phases"][i]
  if settings.get("source_jitter"):
    # Anywhere in the source cell (the phases that round to it), as the controller's
    # switch, made at a control step, lands (`tensor.verification`).
    offsets = np.random.default_rng([settings["seed"], k, 1]).random(num_worlds) - 0.5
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
