"""Verifying the best cells of a tensor with fresh samples, against the winner's curse.

Beyond the paper. A cell's Γ is the mean of its few repetitions, so the argmax of Q over
many cells lands on a lucky cell more often than on a good one: on 24×24 cells of 4
repetitions, the paper's picks for sit→trot and sit→jump survived 0.83 and 0.67 on twelve
held-out samples, against the 1.00 of their own four (`experiments.selection_truth`).
The samples that chose a cell cannot also vouch for it.

`verify` simulates each pair's best cells again, `repetitions` times each, with a seed of
its own, and keeps those samples apart in a second, sparsely filled `TransitionTensor` of
the same grid (the "verification"). A verified cell's quality is then ψ_w(δ) · Γ_v, with
Γ_v the mean Γ over its fresh samples alone; unverified cells keep Q_w
(`quality.quality(tensor, verification=...)`, selection "verified"). Round by round, each
pair whose argmax is not yet verified gets its `cells_per_round` best unverified cells
verified, until the argmax of every pair is a verified cell or the pair has had
`max_cells` verified. ψ still comes from the original samples: it pools a neighbourhood
of cells, so one lucky cell moves it little.

The fresh samples also ask a cell what the controller asks of it. Population switches at
the cell's grid phase φ_i exactly; the `UnifiedController` switches at a control step,
whose phase is anywhere among those that round to the cell (a jump's 0.025 s step is
5% of its cycle, a 12-cell grid's cell 8%). Jump→stand at (10/12, 5/12) survives 0.98 at
φ_i and 0.85-0.88 at 0.02-0.04 of a cycle off it (256 switches each). So by default each
fresh sample's source phase is drawn uniformly from the cell (`source_jitter`).

The result is the same for a run killed and resumed: each round's cells are recorded
before they are simulated, and its chunks are seeded by their global index, as in
population.
"""

import dataclasses
import functools
import os
import time

import numpy as np
from tqdm import tqdm

from tmt_dmc import utils
from tmt_dmc.tensor import population, storage
from tmt_dmc.tensor.quality import BETA, _preferences, quality
from tmt_dmc.tensor.transition_tensor import TransitionTensor

DEFAULT_SEED = 100
SUFFIX = "_verified.npz"


def path_for(tensor_path):
  """Where the verification of the tensor at `tensor_path` lives: <tensor>_verified.npz."""
  return os.fspath(tensor_path).removesuffix(".npz") + SUFFIX


def candidates(tables, max_cells, cells_per_round):
  """The cells [m, i, n, j] to verify next: for each pair whose argmax is unverified, its
  best unverified cells (at most `cells_per_round`, and `max_cells` verified in all)."""
  cells = []
  count = len(tables.vocabulary)
  for m in range(count):
    for n in range(count):
      if m == n:
        continue
      scores = tables.verified_quality[m, :, n, :].ravel()
      verified = tables.verified[m, :, n, :].ravel()
      budget = max_cells - int(verified.sum())
      if verified[np.argmax(scores)] or budget <= 0:
        continue
      order = [k for k in np.argsort(-scores, kind="stable") if not verified[k]]
      for k in order[: min(cells_per_round, budget)]:
        i, j = divmod(int(k), tables.destination_cells)
        cells.append([m, i, n, j])
  return cells


def summary(tables):
  """Per pair "m:n": the verified pick and the paper's, each with Q, Γ and (if verified)
  ψ · Γ_v and Γ_v, and how many cells were verified."""

  def cell(m, n, i, j):
    w = (m, i, n, j)
    return {
      "cell": [int(i), int(j)],
      "verified": bool(tables.verified[w]),
      "quality": float(tables.quality[w]),
      "outcome": float(tables.consolidated[w]),
      "verified_quality": float(tables.verified_quality[w]) if tables.verified[w] else None,
      "verified_outcome": float(tables.verified_consolidated[w]) if tables.verified[w] else None,
    }

  rows = {}
  for m, source in enumerate(tables.vocabulary):
    for n, destination in enumerate(tables.vocabulary):
      if m == n:
        continue
      shape = tables.quality[m, :, n, :].shape
      pick = np.unravel_index(np.argmax(tables.verified_quality[m, :, n, :]), shape)
      paper = np.unravel_index(np.argmax(tables.quality[m, :, n, :]), shape)
      rows[f"{source}:{destination}"] = {
        "cells_verified": int(tables.verified[m, :, n, :].sum()),
        "pick": cell(m, n, *pick),
        "paper_pick": cell(m, n, *paper),
      }
  return rows


def verify(
  templates,
  tensor,
  repetitions=16,
  seed=DEFAULT_SEED,
  max_cells=16,
  cells_per_round=4,
  preferences=None,
  delta=None,
  beta=None,
  num_worlds=256,
  path=None,
  resume=True,
  progress=True,
  num_threads=None,
  workers=None,
  max_chunks=None,
  source_jitter=True,
):
  """Verifies (or resumes verifying) `tensor`'s best cells; returns the verification tensor.

  Args:
    templates: dict motion -> template, those the tensor was built with (checked by hash).
    tensor: the `TransitionTensor` to verify.
    repetitions: fresh samples per verified cell.
    seed: the fresh samples' seed; use one the tensor was not built with.
    max_cells, cells_per_round: see the module docstring.
    preferences, delta, beta: of the quality whose argmax is verified.
    path: where to save after every chunk (and resume from).
    max_chunks: stop after simulating this many chunks (None: until done), as a kill would.
    source_jitter: sample each fresh switch at a source phase drawn uniformly from the
      cell (the phases that round to it), where the controller's switches land, rather
      than at the cell's grid phase, where population samples.

  Raises:
    ValueError: for templates other than the tensor's, a bad setting, or a file at
      `path` made with other settings or for another tensor.
  """
  beta = BETA if beta is None else beta
  hashes = _checked_templates(templates, tensor, repetitions, max_cells, cells_per_round)
  settings = {
    "verifies": tensor.fingerprint(),
    "seed": int(seed),
    "max_cells": int(max_cells),
    "cells_per_round": int(cells_per_round),
    "preferences": dict(vars(_preferences(preferences))),
    "delta": delta,
    "beta": float(beta),
    "source_jitter": bool(source_jitter),
  }
  run = _Run(templates, tensor, path, time.time(), progress, repetitions, num_worlds)
  run.make_workers = functools.partial(
    population.LocalWorkers, tensor.vocabulary, num_worlds, seed, num_threads, workers
  )
  run.verification = _opened(tensor, path, resume, settings, repetitions, hashes)
  meta = run.verification.metadata
  run.spent_before = float(meta.get("population_wall_s", 0.0))
  run.simulation = _simulation(tensor, meta, num_worlds, seed, source_jitter)
  budget = np.inf if max_chunks is None else max_chunks
  try:
    while True:
      if meta["pending"] is None:
        tables = quality(tensor, preferences, beta, delta, verification=run.verification)
        cells = candidates(tables, max_cells, cells_per_round)
        if not cells:
          break
        meta["pending"] = cells
        run.save()
      complete, simulated = _verify_round(run, budget)
      if not complete:
        break  # out of max_chunks: the round stays pending, for a resumed run
      budget -= simulated
  finally:
    if run.workers is not None:
      run.workers.close()
  return run.verification


@dataclasses.dataclass
class _Run:
  """A verification under way: what its rounds simulate, and where it is saved."""

  templates: dict
  tensor: TransitionTensor
  path: str | None
  started: float  # time.time() when this call began
  progress: bool
  repetitions: int
  num_worlds: int  # samples a chunk
  make_workers: object = None  # () -> `population.LocalWorkers`
  verification: TransitionTensor = None
  spent_before: float = 0.0  # seconds spent by the runs this one resumes
  simulation: dict = None  # `population.LocalWorkers.run`'s settings
  workers: population.LocalWorkers = None  # started once there is a chunk to simulate

  def save(self):
    meta = self.verification.metadata
    meta["population_wall_s"] = self.spent_before + time.time() - self.started
    if self.path:
      storage.save(self.verification, self.path)


def _checked_templates(templates, tensor, repetitions, max_cells, cells_per_round):
  """The hashes of the tensor's templates in `templates`, after checking the counts, that
  `templates` are the tensor's, and that the tensor has samples to verify."""
  for name, value in (
    ("repetitions", repetitions),
    ("max_cells", max_cells),
    ("cells_per_round", cells_per_round),
  ):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
      raise ValueError(f"{name} must be a positive integer; got {value!r}")
  missing = [name for name in tensor.vocabulary if name not in templates]
  if missing:
    raise ValueError(f"no template for {missing}; templates given: {sorted(templates)}")
  hashes = storage.template_hashes(templates, tensor.vocabulary)
  storage.check_templates(tensor, hashes)
  if not tensor.filled.any():
    raise ValueError("the tensor is empty: build it first")
  return hashes


def _opened(tensor, path, resume, settings, repetitions, hashes):
  """The verification at `path` to resume (made with these `settings`, else a ValueError),
  or a new, empty one of `tensor`'s grid."""
  if path and resume and os.path.exists(path):
    verification = storage.load(path, expected_templates=hashes)
    recorded = {key: verification.metadata.get(key) for key in settings}
    if recorded != settings or verification.repetitions != repetitions:
      raise ValueError(
        f"{path} holds a verification made with {recorded} and {verification.repetitions} "
        f"repetitions; asked for {settings} and {repetitions}: delete the file, pass "
        "--noresume, or pass the same settings"
      )
    return verification
  return TransitionTensor.empty(
    tensor.vocabulary,
    tensor.source_cells,
    tensor.destination_cells,
    repetitions,
    metadata={
      **settings,
      "templates": hashes,
      "code_version": utils.code_version(),
      "steady_state": tensor.metadata["steady_state"],
      "warmup_s": tensor.metadata.get("warmup_s", 1.0),
      "horizon_s": tensor.metadata.get("horizon_s", 5.0),
      "rounds": 0,
      "next_chunk": 0,
      "pending": None,
    },
  )


def _simulation(tensor, meta, num_worlds, seed, source_jitter):
  """The settings `population.LocalWorkers.run` simulates the fresh samples with: the
  tensor's grid, and the warm-up, horizon and "stable" thresholds the verification
  recorded from it."""
  return {
    "num_worlds": num_worlds,
    "seed": int(seed),
    "warmup_s": meta["warmup_s"],
    "horizon_s": meta["horizon_s"],
    "steady": meta["steady_state"],
    "vocabulary": tensor.vocabulary,
    "source_phases": tensor.source_phases,
    "destination_phases": tensor.destination_phases,
    "source_jitter": bool(source_jitter),
  }


def _verify_round(run, budget):
  """Simulates the pending round's chunks not yet filled (at most `budget` of them),
  saving after each. Returns (whether the whole round is in, and then recorded as done;
  the chunks simulated)."""
  verification, repetitions, num_worlds = run.verification, run.repetitions, run.num_worlds
  meta = verification.metadata
  cells = np.asarray(meta["pending"], dtype=np.int64)
  samples = np.array(
    [(m, i, n, j, r) for m, i, n, j in cells for r in range(repetitions)], dtype=np.int64
  )
  # Chunks are numbered across rounds, and each seeded by its number, as in population.
  first = int(meta["next_chunk"])
  chunks = {
    first + c: samples[start : start + num_worlds]
    for c, start in enumerate(range(0, len(samples), num_worlds))
  }
  todo = [k for k, chunk in chunks.items() if not verification.filled[tuple(chunk.T)].all()]
  done = len(chunks) - len(todo)
  if len(todo) > budget:
    todo = todo[: int(budget)]
  if run.workers is None:
    run.workers = run.make_workers()
  # The bar's total is where this call stops: the chunks done and those the budget allows.
  bar = tqdm(
    total=done + len(todo),
    initial=done,
    unit="chunk",
    desc=f"verifying, round {meta['rounds'] + 1}: {len(cells)} cells, {len(chunks)} chunks",
    disable=not run.progress,
  )
  try:
    for k, outcome in run.workers.run(run.templates, chunks, todo, run.simulation):
      _record(verification, chunks[k], outcome)
      run.save()
      bar.update(1)
  finally:
    bar.close()
  if not all(verification.filled[tuple(chunk.T)].all() for chunk in chunks.values()):
    return False, len(todo)
  meta["next_chunk"] = first + len(chunks)
  meta["rounds"] += 1
  meta["pending"] = None
  run.save()
  return True, len(todo)


def _record(verification, chunk, outcome):
  """Stores one simulated chunk's outcomes (its worlds beyond the chunk are padding)."""
  count = len(chunk)
  m, i, n, j, r = chunk.T
  verification.set_samples(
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
    speed=None if outcome.get("speed") is None else outcome["speed"][:count],
  )
