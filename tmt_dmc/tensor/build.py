"""Builds (or resumes building) the transition tensor of a vocabulary from the templates.

    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump          # out/tensors/
    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --ship   # the shipped tensor
    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --backend=ray --address=HOST:6379

Uses the shipped templates (`tmt_dmc.templates.load`), writes `--out` (default
`out/tensors/<vocab>.npz`; `--ship`: the package's `tmt_dmc/tensor/data/<vocab>.npz`)
after every chunk, and resumes from it when killed (same flags; a resume with settings
that change the samples is refused, naming the flag). The result depends on the
templates, the grid, the seed and --num_worlds (which cuts the samples into chunks, each
with its own generator), and on --source_jitter and --steady_speed_bins; not on
--threads, --workers or the backend.
"""

import json
import os
import time

import torch
from absl import app, flags

from tmt_dmc import templates, utils
from tmt_dmc.tensor import population, storage, transitions

FLAGS = flags.FLAGS
flags.DEFINE_list("vocab", ["trot", "canter", "jump"], "Motions of the vocabulary.")
flags.DEFINE_string("out", None, "Tensor file (default out/tensors/<vocab>.npz).")
flags.DEFINE_bool(
  "ship", False, "Write the package's shipped tensor, tmt_dmc/tensor/data/<vocab>.npz."
)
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


OUT_DIR = os.path.join("out", "tensors")


def check_flags():
  """The flags checked before any work; returns (vocabulary, output path)."""
  vocabulary = storage.check_vocabulary(FLAGS.vocab, "--vocab", error=app.UsageError)
  for name in ("cells", "repetitions", "num_worlds", "steady_speed_bins"):
    utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  utils.check_count("--seed", FLAGS.seed, minimum=0, error=app.UsageError)
  for name in ("threads", "workers"):
    if FLAGS[name].value is not None:
      utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  if FLAGS.ship and FLAGS.out:
    raise app.UsageError("--ship writes the shipped tensor, --out another file: give one")
  if FLAGS.ship:
    path = storage.default_path(vocabulary)
  else:
    path = FLAGS.out or os.path.join(OUT_DIR, "_".join(vocabulary) + ".npz")
  utils.check_writable(path, "--out", error=app.UsageError)
  return vocabulary, path


def main(argv):
  del argv
  vocabulary, path = check_flags()
  torch.set_num_threads(1)
  loaded = {name: templates.load(name) for name in vocabulary}
  started = time.time()
  try:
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
  except population.ResumeRefused as error:  # other settings, or a stale or broken file
    raise app.UsageError(str(error)) from error
  summary = {
    "path": os.path.relpath(path),
    "fill_fraction": tensor.fill_fraction(),
    "wall_s_this_run": time.time() - started,
    "alive_fraction": float(tensor.alive[tensor.valid].mean()),
  }
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
