r"""Transition quality over a whole tensor: vectorized `quality` against the loop reference.

Builds a synthetic `TransitionTensor` (random outcomes with falls, never-stabilized and
diverged samples) and times `tmt_dmc.tensor.quality` (cyclic window sums) beside
`quality_reference` (loops over cells, neighbours and repetitions), checks that they
agree, and prints both times and the speed-up. The issue's bar: the vectorized tables of
a whole tensor at the default grid (3 motions, 24 x 24 cells, 4 repetitions) in under a
second.

    python -m experiments.tensor_quality --vocab_size=3 --cells=24 --repetitions=4 \
        --json_out=out/tensor_quality.json
"""

import json
import platform
import time

import numpy as np
from absl import app, flags

from tmt_dmc import motions
from tmt_dmc.tensor import TransitionTensor, quality, quality_reference

FLAGS = flags.FLAGS
flags.DEFINE_integer("vocab_size", 3, "Motions in the synthetic vocabulary (>= 2).")
flags.DEFINE_integer("cells", 24, "Phase cells along both φ and ω (P = Q).")
flags.DEFINE_integer("repetitions", 4, "Samples per cell (R).")
flags.DEFINE_integer("repeats", 5, "Timed runs of the vectorized version (the best counts).")
flags.DEFINE_integer("seed", 0, "Seed of the synthetic outcomes.")
flags.DEFINE_string("json_out", None, "Where to write the results as JSON (optional).")

BAR_S = 1.0
TABLES = ("consolidated", "alive_fraction", "variance", "stability", "quality")


def synthetic_tensor(vocab_size, cells, repetitions, seed=0):
  """A full tensor of random outcomes: ~25% falls, ~5% never stabilized, ~3% diverged."""
  if vocab_size < 2:
    raise ValueError(f"vocab_size must be >= 2; got {vocab_size}")
  names = list(motions.MOTIONS[:vocab_size])
  names += [f"motion_{k}" for k in range(len(names), vocab_size)]
  tensor = TransitionTensor.empty(names, cells, cells, repetitions, metadata={"synthetic": seed})
  rng = np.random.default_rng(seed)
  shape = (cells, cells, repetitions)
  i, j, r = np.meshgrid(np.arange(cells), np.arange(cells), np.arange(repetitions), indexing="ij")
  for m, n in tensor.pairs():
    alive = rng.random(shape) > 0.25
    duration = np.where(alive, rng.uniform(0.2, 3.0, shape), np.nan)
    duration[rng.random(shape) < 0.05] = np.nan
    tensor.set_samples(
      m,
      n,
      i,
      j,
      r,
      alive=alive,
      diverged=rng.random(shape) < 0.03,
      duration=duration,
      effort=rng.uniform(0.5, 4.0, shape),
      accuracy=rng.uniform(0.0, 30.0, shape),
    )
  return tensor


def timed(function, *args):
  start = time.perf_counter()
  result = function(*args)
  return time.perf_counter() - start, result


def run(vocab_size=3, cells=24, repetitions=4, repeats=5, seed=0):
  tensor = synthetic_tensor(vocab_size, cells, repetitions, seed)
  quality(tensor)  # warm-up: first-call overheads are not the computation
  vectorized_s, vectorized = min(
    (timed(quality, tensor) for _ in range(max(1, repeats))), key=lambda run: run[0]
  )
  reference_s, reference = timed(quality_reference, tensor)
  difference = max(
    float(np.max(np.abs(getattr(vectorized, name) - getattr(reference, name)))) for name in TABLES
  )
  count = len(tensor.vocabulary)
  return {
    "vocabulary": list(tensor.vocabulary),
    "grid": [count, cells, count, cells, repetitions],
    "cells": count * (count - 1) * cells * cells,
    "samples": count * (count - 1) * cells * cells * repetitions,
    "vectorized_s": vectorized_s,
    "reference_s": reference_s,
    "speedup": reference_s / vectorized_s,
    "max_abs_difference": difference,
    "bar_s": BAR_S,
    "meets_bar": vectorized_s < BAR_S,
    "machine": platform.processor() or platform.machine(),
    "numpy": np.__version__,
  }


def main(argv):
  if len(argv) > 1:
    raise app.UsageError(f"Unexpected arguments: {argv[1:]}")
  results = run(FLAGS.vocab_size, FLAGS.cells, FLAGS.repetitions, FLAGS.repeats, FLAGS.seed)
  print(f"tensor {tuple(results['grid'])}: {results['cells']} cells, {results['samples']} samples")
  print(
    f"  vectorized quality():  {results['vectorized_s'] * 1e3:10.2f} ms (best of {FLAGS.repeats})"
  )
  print(f"  quality_reference():   {results['reference_s'] * 1e3:10.2f} ms")
  print(f"  speed-up:              {results['speedup']:10.1f} x")
  print(f"  max |difference|:      {results['max_abs_difference']:10.2e}")
  verdict = "meets" if results["meets_bar"] else "MISSES"
  print(f"  {verdict} the bar: a whole tensor in under {BAR_S:g} s")
  if FLAGS.json_out:
    with open(FLAGS.json_out, "w") as json_file:
      json.dump(results, json_file, indent=2)
    print(f"\nwrote {FLAGS.json_out}")


if __name__ == "__main__":
  app.run(main)
