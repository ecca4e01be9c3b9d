"""Builds (or resumes building) the transition tensor of a vocabulary from the templates.

    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump
    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --backend=ray --address=HOST:6379

Uses the shipped templates (`tmt_dmc.templates.load`), writes
`tmt_dmc/tensor/data/<vocab>.npz` after every chunk, and resumes from it when killed
(same flags). The result depends only on the templates, the grid and the seed.
"""

import json
import os
import time

import torch
from absl import app, flags

from tmt_dmc import motions, templates
from tmt_dmc.tensor import population, storage, transitions

FLAGS = flags.FLAGS
flags.DEFINE_list("vocab", ["trot", "canter", "jump"], "Motions of the vocabulary.")
flags.DEFINE_string("out", None, "Tensor file (default tmt_dmc/tensor/data/<vocab>.npz).")
flags.DEFINE_integer("cells", 24, "Phase cells along both the source and destination axes.")
flags.DEFINE_integer("repetitions", 4, "Samples per (phi, omega) cell.")
flags.DEFINE_integer("seed", 0, "Seed.")
flags.DEFINE_integer("num_worlds", 256, "Samples simulated together.")
flags.DEFINE_integer("threads", None, "Physics threads (default: all cores).")
flags.DEFINE_integer(
  "workers", None, "--backend=local: chunks simulated at once, on threads (default: one per core)."
)
flags.DEFINE_integer(
  "steady_speed_bins",
  transitions.STEADY_SPEED_BINS,
  "Measure each destination's 'stable' thresholds in this many bins of its speed range.",
)
flags.DEFINE_bool(
  "source_jitter",
  False,
  "Beyond the paper: switch anywhere in each source cell (where the controller's switches "
  "land), not at its grid phase.",
)
flags.DEFINE_bool("resume", True, "Continue a partly built file instead of starting over.")
flags.DEFINE_enum("backend", "local", ["local", "ray"], "Where to simulate.")
flags.DEFINE_string("address", None, "--backend=ray: the cluster's address (default: start one).")


def main(argv):
  del argv
  torch.set_num_threads(1)
  unknown = [m for m in FLAGS.vocab if m not in motions.MOTIONS]
  if unknown:
    raise app.UsageError(f"unknown motions {unknown}; valid: {', '.join(motions.MOTIONS)}")
  vocabulary = tuple(FLAGS.vocab)
  loaded = {name: templates.load(name) for name in vocabulary}
  path = FLAGS.out or storage.default_path(vocabulary)
  started = time.time()
  tensor = population.populate(
    loaded,
    vocabulary,
    FLAGS.cells,
    FLAGS.cells,
    FLAGS.repetitions,
    seed=FLAGS.seed,
    num_worlds=FLAGS.num_worlds,
    path=path,
    resume=FLAGS.resume,
    num_threads=FLAGS.threads,
    workers=FLAGS.workers,
    backend=FLAGS.backend,
    ray_address=FLAGS.address,
    steady_speed_bins=FLAGS.steady_speed_bins,
    source_jitter=FLAGS.source_jitter,
  )
  summary = {
    "path": os.path.relpath(path),
    "fill_fraction": tensor.fill_fraction(),
    "wall_s_this_run": time.time() - started,
    "alive_fraction": float(tensor.alive[tensor.valid].mean()),
  }
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
