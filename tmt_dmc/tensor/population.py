"""Populating the transition tensor: every ordered pair, every (phi, omega) cell, R times.

Samples are enumerated once, shuffled with the seed, and cut into chunks of
`num_worlds`; each chunk is simulated batched (`transitions.simulate`) with a random
generator seeded by (seed, chunk), and the tensor is saved atomically after every chunk.
A run killed at any moment resumes from its last finished chunk, and since every chunk
is simulated exactly as it would have been, the result is the same as an uninterrupted
run, bit for bit.
"""

import os
import subprocess

import numpy as np
from tqdm import tqdm

from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import storage, transitions
from tmt_dmc.tensor.outcomes import TransitionTensor


def code_version():
  try:
    return subprocess.run(
      ["git", "rev-parse", "--short", "HEAD"],
      capture_output=True,
      text=True,
      check=True,
      cwd=os.path.dirname(__file__),
    ).stdout.strip()
  except (OSError, subprocess.CalledProcessError):
    return "unknown"


def template_hashes(templates, vocabulary):
  return {name: templates[name].content_hash for name in vocabulary}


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
  max_chunks=None,
):
  """Fills (or resumes filling) a `TransitionTensor`; returns it, saved at `path` if given."""
  vocabulary = tuple(vocabulary)
  missing = [name for name in vocabulary if name not in templates]
  if missing:
    raise ValueError(f"no template for {missing}; templates given: {sorted(templates)}")
  hashes = template_hashes(templates, vocabulary)
  if path and resume and os.path.exists(path):
    tensor = storage.load(path, expected_templates=hashes)
    grid = (tensor.source_cells, tensor.destination_cells, tensor.repetitions)
    if grid != (source_cells, destination_cells, repetitions) or tensor.metadata["seed"] != seed:
      raise ValueError(
        f"{path} holds a tensor of grid {grid} and seed {tensor.metadata['seed']}; asked for "
        f"{(source_cells, destination_cells, repetitions)} and seed {seed}: delete the file or "
        "pass the same settings"
      )
  else:
    effort = transitions.cycle_effort(templates, vocabulary, seed=seed, num_threads=num_threads)
    tensor = TransitionTensor.empty(
      vocabulary,
      source_cells,
      destination_cells,
      repetitions,
      metadata={
        "templates": hashes,
        "seed": seed,
        "code_version": code_version(),
        "effort_per_cycle": effort,
        "warmup_s": warmup_s,
        "horizon_s": horizon_s,
        "stable_pose_error": transitions.STABLE_POSE_ERROR,
        "stable_contact_agreement": transitions.STABLE_CONTACT_AGREEMENT,
        "num_worlds": num_worlds,
      },
    )
  effort = tensor.metadata["effort_per_cycle"]
  chunks = sample_chunks(tensor, num_worlds, seed)
  todo = [k for k, chunk in enumerate(chunks) if not tensor.filled[tuple(chunk.T)].all()]
  if max_chunks is not None:
    todo = todo[:max_chunks]
  worlds = SwitchingWorlds(vocabulary, num_worlds, num_threads=num_threads, seed=seed)
  bar = tqdm(
    total=len(chunks),
    initial=len(chunks) - len(todo),
    unit="chunk",
    desc="populating",
    disable=not progress,
  )
  try:
    for k in todo:
      chunk = chunks[k]
      count = len(chunk)
      # The last chunk is padded by repeating samples; the copies are discarded.
      padded = np.resize(chunk, (num_worlds, 5))
      m, i, n, j, _ = padded.T
      worlds.rng = np.random.default_rng([seed, k])
      outcome = transitions.simulate(
        worlds,
        templates,
        m,
        tensor.source_phases[i],
        n,
        tensor.destination_phases[j],
        effort,
        warmup_s=warmup_s,
        horizon_s=horizon_s,
      )
      m, i, n, j, r = chunk.T
      tensor.set_samples(
        m,
        n,
        i,
        j,
        r,
        alive=outcome.alive[:count],
        diverged=outcome.diverged[:count],
        duration=outcome.duration[:count],
        effort=outcome.effort[:count],
        accuracy=outcome.accuracy[:count],
      )
      if path:
        storage.save(tensor, path)
      bar.update(1)
  finally:
    bar.close()
    worlds.close()
  return tensor
