"""Builds (or resumes building) the transition tensor of a vocabulary from the templates.

    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump          # out/tensors/
    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --ship   # the shipped tensor
    python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --backend=ray --address=HOST:6379

Uses the shipped templates, or yours from `--templates_dir`, writes `--out` (default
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

from tmt_dmc import config as settings
from tmt_dmc import templates, utils
from tmt_dmc.tensor import population, storage
from tmt_dmc.tensor.population import PopulationConfig

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "vocab", ["trot", "canter", "jump"], "Motions of the vocabulary: names or .npz clip paths."
)
flags.DEFINE_string(
  "templates_dir", None, "Folder of your own templates (<motion>.pt); others are the shipped ones."
)
flags.DEFINE_string("out", None, "Tensor file (default out/tensors/<vocab>.npz).")
flags.DEFINE_bool(
  "ship", False, "Write the package's shipped tensor, tmt_dmc/tensor/data/<vocab>.npz."
)
flags.DEFINE_integer("cells", 24, "Phase cells along both the source and destination axes.")
# The rest, from the fields of `PopulationConfig`: names, defaults and help.
settings.define_flags(PopulationConfig, exclude=("source_cells", "destination_cells"))


OUT_DIR = os.path.join("out", "tensors")


def check_flags():
  """The flags checked before any work; returns (vocabulary, its templates, output path)."""
  names, loaded = templates.vocabulary_from_flag(FLAGS.vocab, FLAGS.templates_dir)
  vocabulary = storage.check_vocabulary(names, "--vocab", error=app.UsageError)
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
  return vocabulary, loaded, path


def main(argv):
  del argv
  vocabulary, loaded, path = check_flags()
  torch.set_num_threads(1)
  started = time.time()
  config = settings.from_flags(
    PopulationConfig, source_cells=FLAGS.cells, destination_cells=FLAGS.cells
  )
  try:
    tensor = population.populate(loaded, vocabulary, config, path=path)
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
