"""Verifies the best cells of a tensor with fresh samples (`tensor.resampling`).

    python -m tmt_dmc.tensor.verify --vocab=trot,canter,jump,pace,stand,sit
    python -m tmt_dmc.tensor.evaluate --vocab=... --selection=verified

Reads the tensor (default: the shipped one of --vocab), writes the verification next to
it (`<vocab>_verified.npz`) after every chunk, and resumes from it when killed (same
flags). Prints, per pair, whether the argmax is verified and how the paper's pick fared on
its fresh samples.
"""

import json
import os

import torch
from absl import app, flags

from tmt_dmc import templates, utils
from tmt_dmc.tensor import resampling, storage, success
from tmt_dmc.tensor.quality import BETA, quality

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "vocab", ["trot", "canter", "jump"], "Motions of the vocabulary: names or .npz clip paths."
)
flags.DEFINE_string(
  "templates_dir", None, "Folder of your own templates (<motion>.pt); others are the shipped ones."
)
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for --vocab).")
flags.DEFINE_string("out", None, "Verification file (default: next to the shipped tensor).")
flags.DEFINE_integer("repetitions", 16, "Fresh samples per verified cell.")
flags.DEFINE_integer("seed", resampling.DEFAULT_SEED, "Seed of the fresh samples.")
flags.DEFINE_integer("max_cells", 16, "Most cells verified per pair.")
flags.DEFINE_integer("cells_per_round", 4, "Cells verified per pair and round.")
flags.DEFINE_float(
  "delta", None, "psi's neighbourhood half-width (phase fraction; default a cell)."
)
flags.DEFINE_bool(
  "source_jitter", True, "Fresh samples anywhere in the source cell, not at its grid phase."
)
flags.DEFINE_list("preferences", None, success.PREFERENCES_HELP)
flags.DEFINE_integer("num_worlds", 256, "Samples simulated together.")
flags.DEFINE_integer("threads", None, "Physics threads (default: every core this process may use).")
flags.DEFINE_bool("resume", True, "Continue a partly made file instead of starting over.")
flags.DEFINE_string("json_out", None, "Where to write the per-pair summary.")
flags.DEFINE_string(
  "plot", None, "Where to write a PNG of every verified cell's Q against its fresh ψ·Γ_v."
)


def plot(tables, pairs, path):
  """Q from the cell's own samples against ψ·Γ_v from its fresh ones, every verified cell:
  the winner's curse shows as the top cells falling below the diagonal."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  cells = tables.verified
  first, fresh = tables.quality[cells], tables.verified_quality[cells]
  figure, ax = plt.subplots(figsize=(6.4, 5.6))
  ax.scatter(first, fresh, s=12, color="0.6", label="verified cells")
  for key, marker, colour, label in (
    ("paper_pick", "*", "tab:red", "the paper's pick (argmax Q)"),
    ("pick", "D", "tab:blue", "the verified pick"),
  ):
    xs = [row[key]["quality"] for row in pairs.values()]
    ys = [row[key]["verified_quality"] for row in pairs.values()]
    ax.scatter(
      xs,
      ys,
      s=60 if marker == "*" else 28,
      marker=marker,
      facecolor="none",
      edgecolor=colour,
      label=label,
    )
  top = max(first.max(), fresh.max()) * 1.05
  ax.plot([0, top], [0, top], color="black", linewidth=0.8, label="fresh = own samples")
  ax.set_xlim(0, top)
  ax.set_ylim(0, top)
  ax.set_xlabel("Q = ψ·Γ from the cell's own samples")
  ax.set_ylabel("ψ·Γ_v from fresh samples")
  ax.set_title(
    f"{len(first)} verified cells of {len(pairs)} pairs ({', '.join(tables.vocabulary)})",
    fontsize=10,
  )
  ax.legend(fontsize=8, loc="upper left")
  figure.tight_layout()
  figure.savefig(path, dpi=90)
  plt.close(figure)


def _number(value):
  return "unverified" if value is None else f"{value:.2f}"


def main(argv):
  del argv
  torch.set_num_threads(1)
  names, loaded = templates.vocabulary_from_flag(FLAGS.vocab, FLAGS.templates_dir)
  vocabulary = tuple(names)
  path = FLAGS.tensor or storage.default_path(vocabulary)
  try:
    tensor = storage.load_for(loaded, path)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(str(error)) from error
  held = storage.read_header(path)["vocabulary"]
  if set(held) != set(vocabulary):  # in any order, but all of it: a verification is of a file
    raise app.UsageError(f"{path} holds {held}, not --vocab={list(vocabulary)}")
  out = FLAGS.out or resampling.path_for(path)
  try:
    preferences = success.parse_preferences(FLAGS.preferences)
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  fresh = resampling.verify(
    loaded,
    tensor,
    repetitions=FLAGS.repetitions,
    seed=FLAGS.seed,
    max_cells=FLAGS.max_cells,
    cells_per_round=FLAGS.cells_per_round,
    preferences=preferences,
    delta=FLAGS.delta,
    beta=BETA,
    num_worlds=FLAGS.num_worlds,
    path=out,
    resume=FLAGS.resume,
    num_threads=FLAGS.threads,
    source_jitter=FLAGS.source_jitter,
  )
  tables = quality(tensor, preferences, delta=FLAGS.delta, verification=fresh)
  pairs = resampling.summary(tables)
  result = {
    "tensor": os.path.relpath(path),
    "verification": os.path.relpath(out),
    "rounds": fresh.metadata["rounds"],
    "samples": int(fresh.filled.sum()),
    "wall_s": fresh.metadata.get("population_wall_s"),
    "argmax_verified": sum(row["pick"]["verified"] for row in pairs.values()),
    "picks_changed": sum(
      row["pick"]["cell"] != row["paper_pick"]["cell"] for row in pairs.values()
    ),
    "pairs": pairs,
  }
  for key, row in pairs.items():
    pick, paper = row["pick"], row["paper_pick"]
    print(
      f"{key:>14}: {row['cells_verified']:2d} cells verified; pick {pick['cell']} "
      f"Q {pick['quality']:.2f} -> {_number(pick['verified_quality'])}; paper's "
      f"{paper['cell']} Q {paper['quality']:.2f} -> {_number(paper['verified_quality'])}"
    )
  print(json.dumps({k: v for k, v in result.items() if k != "pairs"}, indent=2))
  if FLAGS.plot:
    plot(tables, pairs, FLAGS.plot)
    print(f"wrote {FLAGS.plot}")
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
