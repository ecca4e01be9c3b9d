r"""Heatmaps of a transition tensor's slices, like the paper's Figure 3.

    python -m benchmarks.plot_tensor --pair=canter:jump --out=out/tensor_plots

Writes `<m>_<n>.png`: Q[m, :, n, :] (source phase phi against destination phase omega)
beside the alive, duration, effort, accuracy and stability slices, with the chosen
transition (argmax Q) marked; and `all_pairs.png`, a grid of every pair's Q.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

from tmt_dmc import utils  # noqa: E402
from tmt_dmc.tensor import storage  # noqa: E402
from tmt_dmc.tensor.quality import quality  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for --vocab).")
flags.DEFINE_list("vocab", ["trot", "canter", "jump"], "Vocabulary of the shipped tensor.")
flags.DEFINE_list("pair", ["canter:jump"], "Pairs source:destination to plot.")
flags.DEFINE_string("out", "out/tensor_plots", "Output folder.")

PANELS = (
  ("quality", "quality Q = ψ·Γ", "viridis"),
  ("cell_alive_fraction", "alive η", "RdYlGn"),
  ("duration", "duration Δt (s)", "magma_r"),
  ("effort", "effort e", "magma_r"),
  ("accuracy", "accuracy α", "viridis"),
  ("stability", "stability ψ(δ)", "viridis"),
)


def _extent(tables):
  half_p, half_q = 0.5 / tables.source_cells, 0.5 / tables.destination_cells
  return (-half_q, 1 - half_q, 1 - half_p, -half_p)  # omega along x, phi down y


def best_cell(tables, m, n):
  slice_ = tables.quality[m, :, n, :]
  i, j = np.unravel_index(np.argmax(slice_), slice_.shape)
  return i, j


def plot_pair(tables, source, destination, path):
  m, n = tables.index(source), tables.index(destination)
  i, j = best_cell(tables, m, n)
  figure, axes = plt.subplots(2, 3, figsize=(12, 7.2))
  # Cell (i, j) is the phase pair (i / P, j / Q): pixel centres sit on those phases.
  extent = _extent(tables)
  for ax, (field, title, cmap) in zip(axes.ravel(), PANELS, strict=True):
    data = getattr(tables, field)[m, :, n, :]
    image = ax.imshow(
      np.ma.masked_invalid(data), cmap=cmap, extent=extent, aspect="auto", interpolation="nearest"
    )
    ax.plot(
      j / tables.destination_cells,
      i / tables.source_cells,
      "*",
      color="red",
      markersize=14,
      markeredgecolor="white",
    )
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("destination phase ω")
    ax.set_ylabel("source phase φ")
    figure.colorbar(image, ax=ax, fraction=0.046)
  q = tables.quality[m, i, n, j]
  figure.suptitle(
    f"{source} → {destination}: chosen φ*={i / tables.source_cells:.2f}, "
    f"ω*={j / tables.destination_cells:.2f}, Q={q:.3g}, "
    f"alive η(δ)={tables.alive_fraction[m, i, n, j]:.2f}"
  )
  figure.tight_layout()
  figure.savefig(path, dpi=100)
  plt.close(figure)
  return {
    "source_phase": float(i / tables.source_cells),
    "destination_phase": float(j / tables.destination_cells),
    "quality": float(q),
  }


def plot_all_pairs(tables, path):
  count = len(tables.vocabulary)
  figure, axes = plt.subplots(count, count, figsize=(2.6 * count, 2.4 * count), squeeze=False)
  for m, source in enumerate(tables.vocabulary):
    for n, destination in enumerate(tables.vocabulary):
      ax = axes[m, n]
      ax.set_xticks([])
      ax.set_yticks([])
      if m == n:
        ax.axis("off")
        continue
      ax.imshow(tables.quality[m, :, n, :], cmap="viridis", extent=_extent(tables), aspect="auto")
      i, j = best_cell(tables, m, n)
      ax.plot(
        j / tables.destination_cells,
        i / tables.source_cells,
        "*",
        color="red",
        markersize=9,
        markeredgecolor="white",
      )
      ax.set_title(f"{source} → {destination}", fontsize=9)
  figure.suptitle("Q[m, φ, n, ω] of every pair (rows: source, columns: destination)")
  figure.tight_layout()
  figure.savefig(path, dpi=100)
  plt.close(figure)


def parse_pairs(texts, vocabulary):
  """[(source, destination)] of `--pair`, or a UsageError: two different motions of the
  tensor's vocabulary (a motion to itself is the unused diagonal, no quality to plot)."""
  pairs = []
  for text in texts:
    names = text.split(":")
    if len(names) != 2 or names[0] == names[1] or not set(names) <= set(vocabulary):
      raise app.UsageError(
        f"--pair takes source:destination, two different motions of the tensor's vocabulary "
        f"({', '.join(vocabulary)}); got {text!r}"
      )
    pairs.append(tuple(names))
  return pairs


def main(argv):
  del argv
  path = FLAGS.tensor or storage.default_path(tuple(FLAGS.vocab))
  try:
    tensor = storage.load(path)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(str(error)) from error
  pairs = parse_pairs(FLAGS.pair, tensor.vocabulary)
  utils.check_writable(FLAGS.out, "--out", folder=True, error=app.UsageError)
  tables = quality(tensor)
  for source, destination in pairs:
    out = os.path.join(FLAGS.out, f"{source}_{destination}.png")
    chosen = plot_pair(tables, source, destination, out)
    print(f"wrote {out}: {chosen}")
  out = os.path.join(FLAGS.out, "all_pairs.png")
  plot_all_pairs(tables, out)
  print(f"wrote {out}")


if __name__ == "__main__":
  app.run(main)
