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
from matplotlib.patches import Patch, Rectangle  # noqa: E402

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
  ("cell_alive_fraction", "alive η (fraction of samples)", "RdYlGn"),
  ("duration", "duration Δt (s)", "magma_r"),
  ("effort", "effort e (destination cycles of Σ|τ|·dt)", "magma_r"),
  ("accuracy", "accuracy α", "viridis"),
  ("stability", "stability ψ(δ)", "viridis"),
)
# The cells a mean over alive, stabilized samples leaves empty (NaN): hatched, not white,
# as the light end of magma_r is nearly white.
EMPTY_HATCH = {"hatch": "////", "edgecolor": "#9a9a9a", "facecolor": "white", "linewidth": 0}
EMPTY_LABEL = "no sample of the cell stabilized alive in the destination: no mean"
CAPTION = (
  "Hatched cells: no sample of that (φ, ω) cell both survived and stabilized in the "
  "destination within the population's horizon, so duration, effort and accuracy have no "
  "mean there; η, ψ and Q count every sample and are defined everywhere.  Effort: the "
  "transition's summed |joint torque|·dt over the destination's mean per stable cycle "
  "(1 = one plain cycle).  Red star: the chosen transition, argmax Q."
)


def _extent(tables):
  half_p, half_q = 0.5 / tables.source_cells, 0.5 / tables.destination_cells
  return (-half_q, 1 - half_q, 1 - half_p, -half_p)  # omega along x, phi down y


def best_cell(tables, m, n):
  slice_ = tables.quality[m, :, n, :]
  i, j = np.unravel_index(np.argmax(slice_), slice_.shape)
  return i, j


def _hatch_behind(ax, extent):
  """A hatched rectangle under the image: its masked (empty) cells show it."""
  left, right, bottom, top = extent
  ax.add_patch(Rectangle((left, top), right - left, bottom - top, zorder=0, **EMPTY_HATCH))


def plot_pair(tables, source, destination, path):
  m, n = tables.index(source), tables.index(destination)
  i, j = best_cell(tables, m, n)
  figure, axes = plt.subplots(2, 3, figsize=(12, 7.8))
  # Cell (i, j) is the phase pair (i / P, j / Q): pixel centres sit on those phases.
  extent = _extent(tables)
  for ax, (field, title, cmap) in zip(axes.ravel(), PANELS, strict=True):
    data = getattr(tables, field)[m, :, n, :]
    _hatch_behind(ax, extent)
    image = ax.imshow(
      np.ma.masked_invalid(data),
      cmap=cmap,
      extent=extent,
      aspect="auto",
      interpolation="nearest",
      zorder=1,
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
  figure.legend(
    handles=[Patch(label=EMPTY_LABEL, **EMPTY_HATCH)],
    loc="lower left",
    bbox_to_anchor=(0.01, 0.0),
    fontsize=8,
    frameon=False,
  )
  figure.text(0.01, 0.035, CAPTION, fontsize=7.5, wrap=True, va="bottom")
  figure.tight_layout(rect=(0, 0.07, 1, 1))
  figure.savefig(path, dpi=100)
  plt.close(figure)
  return {
    "source_phase": float(i / tables.source_cells),
    "destination_phase": float(j / tables.destination_cells),
    "quality": float(q),
  }


def plot_all_pairs(tables, path):
  """Every pair's Q on one colour scale (0 to the largest Q of any pair), with phase ticks
  and labels on the outer axes, and each pair's chosen transition starred."""
  count = len(tables.vocabulary)
  figure, axes = plt.subplots(
    count,
    count,
    figsize=(2.7 * count + 1.4, 2.5 * count + 0.9),
    squeeze=False,
    layout="constrained",
  )
  top = float(np.nanmax(tables.quality))  # the diagonal is all zeros: no effect on the top
  norm = matplotlib.colors.Normalize(vmin=0.0, vmax=top if top > 0 else 1.0)
  ticks = [0.0, 0.25, 0.5, 0.75]
  image = None
  for m, source in enumerate(tables.vocabulary):
    for n, destination in enumerate(tables.vocabulary):
      ax = axes[m, n]
      if m == n:
        ax.axis("off")
        ax.text(
          0.5,
          0.5,
          f"{source}\n(no transition\nto itself)",
          ha="center",
          va="center",
          fontsize=8,
          color="#777777",
          transform=ax.transAxes,
        )
        continue
      image = ax.imshow(
        tables.quality[m, :, n, :],
        cmap="viridis",
        norm=norm,
        extent=_extent(tables),
        aspect="auto",
        interpolation="nearest",
      )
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
      ax.set_xticks(ticks)
      ax.set_yticks(ticks)
      ax.tick_params(labelsize=7)
      ax.set_xlabel("destination phase ω", fontsize=8)
      ax.set_ylabel("source phase φ", fontsize=8)
  figure.suptitle(
    "Q[m, φ, n, ω] of every pair, on one colour scale\n"
    "(rows: source m, columns: destination n; red star: argmax Q)",
    fontsize=10,
  )
  figure.colorbar(image, ax=axes, fraction=0.04, pad=0.02, label="quality Q = ψ·Γ")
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
