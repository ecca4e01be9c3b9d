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

from tmt_dmc import config as settings
from tmt_dmc import templates
from tmt_dmc.tensor import population, storage
from tmt_dmc.tensor.population import PopulationConfig

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "vocab", ["trot", "canter", "jump"], "Motions of the vocabulary: names or .npz clip paths."
)
flags.DEFINE_string(
  "templates_dir", None, "Folder of your own templates (<motion>.pt); others are the shipped ones."
)
flags.DEFINE_string("out", None, "Tensor file (default tmt_dmc/tensor/data/<vocab>.npz).")
flags.DEFINE_integer("cells", 24, "Phase cells along both the source and destination axes.")
# The rest, from the fields of `PopulationConfig`: names, defaults and help.
settings.define_flags(PopulationConfig, exclude=("source_cells", "destination_cells"))


def main(argv):
  del argv
  torch.set_num_threads(1)
  names, loaded = templates.vocabulary_from_flag(FLAGS.vocab, FLAGS.templates_dir)
  vocabulary = tuple(names)
  path = FLAGS.out or storage.default_path(vocabulary)
  started = time.time()
  config = settings.from_flags(
    PopulationConfig, source_cells=FLAGS.cells, destination_cells=FLAGS.cells
  )
  tensor = population.populate(loaded, vocabulary, config, path=path)
  summary = {
    "path": os.path.relpath(path),
    "fill_fraction": tensor.fill_fraction(),
    "wall_s_this_run": time.time() - started,
    "alive_fraction": float(tensor.alive[tensor.valid].mean()),
  }
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
