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

Growing a tensor instead (`tmt_dmc.tensor.growth`): only the ordered pairs that involve an
added motion are simulated, with the old tensor's settings; its samples are copied bit for
bit. Resumable and Ray-capable alike.

    python -m tmt_dmc.tensor.build --extend=OLD.npz --add=walk           # out/tensors/
    python -m tmt_dmc.tensor.build --extend=OLD.npz --add=my/bound.npz --templates_dir=DIR
    python -m tmt_dmc.tensor.build --extend=OLD.npz --drop=pace          # a slice, no simulation
    python -m tmt_dmc.tensor.build --extend=OLD.npz --drop=trot --add=trot   # trot's pairs anew
"""

import json
import os
import time

import torch
from absl import app, flags

from tmt_dmc import config as settings
from tmt_dmc import templates, utils
from tmt_dmc.tensor import growth, population, storage
from tmt_dmc.tensor.population import PopulationConfig

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "vocab", ["trot", "canter", "jump"], "Motions of the vocabulary: names or .npz clip paths."
)
flags.DEFINE_string(
  "templates_dir", None, "Folder of your own templates (<motion>.pt); others are the shipped ones."
)
flags.DEFINE_string("out", None, "Tensor file (default out/tensors/<vocab>.npz).")
flags.DEFINE_string(
  "extend", None, "Grow this tensor file instead of building one: --add and --drop motions."
)
flags.DEFINE_list("add", [], "--extend: motions to add (names or .npz clip paths).")
flags.DEFINE_list("drop", [], "--extend: motions to drop (dropped before any are added).")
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
  _check_counts()
  return vocabulary, loaded, _output_path(vocabulary)


def _check_counts():
  for name in ("cells", "repetitions", "num_worlds", "steady_speed_bins", "steady_worlds"):
    utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  utils.check_count("--seed", FLAGS.seed, minimum=0, error=app.UsageError)
  for name in ("threads", "workers"):
    if FLAGS[name].value is not None:
      utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)


def _output_path(vocabulary, source=None):
  """Where the tensor of `vocabulary` goes (--ship, --out or out/tensors/), checked
  writable and, growing the tensor at `source`, not that file."""
  if FLAGS.ship and FLAGS.out:
    raise app.UsageError("--ship writes the shipped tensor, --out another file: give one")
  if FLAGS.ship:
    path = storage.default_path(vocabulary)
  else:
    path = FLAGS.out or os.path.join(OUT_DIR, "_".join(vocabulary) + ".npz")
  if source is not None and os.path.abspath(path) == os.path.abspath(source):
    raise app.UsageError(f"--out: {path} is the --extend file; write the grown tensor elsewhere")
  utils.check_writable(path, "--out", error=app.UsageError)
  return path


def check_extend_flags():
  """--extend's flags checked before any work; returns (the old tensor, the motions to
  add, the templates of every motion kept and added, output path)."""
  usage = {"error": app.UsageError}
  if FLAGS["vocab"].present:
    raise app.UsageError("--vocab builds a tensor, --extend grows one (--add, --drop): give one")
  if not FLAGS.add and not FLAGS.drop:
    raise app.UsageError("--extend needs motions to --add or to --drop")
  _check_counts()
  try:
    header = storage.read_header(FLAGS.extend)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(f"--extend: {error}") from error
  unknown = [name for name in FLAGS.drop if name not in header["vocabulary"]]
  if unknown:
    raise app.UsageError(f"--drop: {unknown} are not in {FLAGS.extend} ({header['vocabulary']})")
  kept = [name for name in header["vocabulary"] if name not in FLAGS.drop]
  # The kept motions' templates first: a user's motion is registered by its checkpoint.
  loaded = templates.vocabulary_from_flag(kept, FLAGS.templates_dir, "--extend")[1] if kept else {}
  added = ()
  if FLAGS.add:
    names, more = templates.vocabulary_from_flag(FLAGS.add, FLAGS.templates_dir, "--add")
    added, loaded = tuple(names), {**loaded, **more}
  present = [name for name in added if name in kept]
  if present:
    raise app.UsageError(
      f"--add: {present} are in {FLAGS.extend} already; --drop them too to simulate their "
      "pairs anew"
    )
  try:
    old = storage.load(FLAGS.extend)
    recorded = growth.protocol(old)
  except ValueError as error:
    raise app.UsageError(f"--extend: {error}") from error
  for field, flag in growth.PROTOCOL_FLAGS.items():
    value = FLAGS[flag[2:]].value
    if FLAGS[flag[2:]].present and value != recorded[field]:
      raise app.UsageError(
        f"{flag}={value}: {FLAGS.extend} was built with {recorded[field]!r}, and its new pairs "
        "are simulated as its old ones were; leave the flag out"
      )
  vocabulary = storage.check_vocabulary(tuple(kept) + added, "the grown vocabulary", **usage)
  return old, added, loaded, _output_path(vocabulary, source=FLAGS.extend)


def _grow(config):
  """--extend: the grown tensor, written; returns it, its path and its step's record."""
  old, added, loaded, path = check_extend_flags()
  torch.set_num_threads(1)
  try:
    tensor = growth.extend(
      loaded,
      old,
      add=added,
      drop_first=FLAGS.drop,
      config=config,
      path=path,
      old_path=FLAGS.extend,
      templates_dir=FLAGS.templates_dir,
    )
  except ValueError as error:  # a changed template, other settings, a stale or broken file
    raise app.UsageError(str(error)) from error
  step = tensor.metadata[growth.GROWTH][-1]
  return tensor, path, {key: step[key] for key in ("added", "pairs", "samples") if key in step}


def main(argv):
  del argv
  started = time.time()
  config = settings.from_flags(
    PopulationConfig, source_cells=FLAGS.cells, destination_cells=FLAGS.cells
  )
  step = {}
  if FLAGS.extend:
    tensor, path, step = _grow(config)
  else:
    vocabulary, loaded, path = check_flags()
    torch.set_num_threads(1)
    try:
      tensor = population.populate(loaded, vocabulary, config, path=path)
    except population.ResumeRefused as error:  # other settings, or a stale or broken file
      raise app.UsageError(str(error)) from error
  summary = {
    "path": os.path.relpath(path),
    "vocabulary": list(tensor.vocabulary),
    **step,
    "fill_fraction": tensor.fill_fraction(),
    "wall_s_this_run": time.time() - started,
    "alive_fraction": float(tensor.alive[tensor.valid].mean()),
  }
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
