r"""How reliable is the cell each selection picks? Scored on a held-out tensor.

    python -m experiments.selection_truth --vocab=sit,trot,jump \
      --tensor=out/sit_trot_jump_24x4.npz --truth=out/sit_trot_jump_24x12_seed1.npz \
      --json_out=benchmarks/results/tensor_selection/truth.json --plot=PATH.png

Each selection ("quality", the paper's Q; "cautious", Q̃; "verified", with --verification;
"stability"; "outcome") picks its
argmax cell of every pair from --tensor; the score is that cell's alive fraction in
--truth, a tensor of the same grid built with another seed (and more repetitions), so
it was not used to choose. In-sample, every argmax looks perfect: its own few samples
all survived. Held out, a selection that trusts a cell's own few samples (the winner's
curse of a fine grid) is found out. The plot shows, per pair, the truth's alive slice
with each selection's pick marked.
"""

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from absl import app, flags  # noqa: E402

from tmt_dmc import utils  # noqa: E402
from tmt_dmc.tensor import storage  # noqa: E402
from tmt_dmc.tensor.quality import SELECTIONS  # noqa: E402
from tmt_dmc.tensor.success import compare_selections  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("vocab", ["trot", "canter", "jump"], "Vocabulary (for the default tensor).")
flags.DEFINE_string("tensor", None, "Tensor to select from (default: the shipped one).")
flags.DEFINE_string("truth", None, "Held-out tensor of the same grid to score the picks on.")
flags.DEFINE_list(
  "selections", None, "Selections to compare (default: all; verified with --verification)."
)
flags.DEFINE_string(
  "verification", None, "The tensor's verification (tmt_dmc.tensor.verify), for 'verified'."
)
flags.DEFINE_float("delta", None, "Neighbourhood half-width as a phase fraction (default 1 cell).")
flags.DEFINE_string("json_out", None, "Where to write the results.")
flags.DEFINE_string("plot", None, "Where to write the PNG.")
flags.mark_flag_as_required("truth")

MARKERS = {"quality": "*", "cautious": "o", "stability": "s", "outcome": "^", "verified": "D"}


def plot(results, truth_alive, vocabulary, path):
  pairs = list(itertools.permutations(range(len(vocabulary)), 2))
  columns = min(3, len(pairs))
  rows = -(-len(pairs) // columns)
  figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.6 * rows), squeeze=False)
  for ax, (m, n) in zip(axes.ravel(), pairs, strict=False):
    data = truth_alive[m, :, n, :]
    image = ax.imshow(data, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto", interpolation="nearest")
    key = f"{vocabulary[m]}:{vocabulary[n]}"
    for selection, result in results.items():
      i, j = result["pairs"][key]["cell"]
      label = f"{selection} ({result['pairs'][key]['held_out_alive']:.2f})"
      ax.plot(
        j,
        i,
        MARKERS.get(selection, "x"),
        markersize=11,
        markeredgecolor="black",
        markerfacecolor="none" if selection != "quality" else "white",
        label=label,
      )
    ax.set_title(f"{vocabulary[m]} → {vocabulary[n]}: held-out alive", fontsize=10)
    ax.set_xlabel("destination cell (ω)")
    ax.set_ylabel("source cell (φ)")
    ax.legend(fontsize=7, loc="lower right", framealpha=0.8)
    figure.colorbar(image, ax=ax, fraction=0.046)
  for ax in axes.ravel()[len(pairs) :]:
    ax.axis("off")
  figure.suptitle("Each selection's pick on the held-out tensor's alive fraction per cell")
  figure.tight_layout()
  figure.savefig(path, dpi=90)
  plt.close(figure)


def main(argv):
  del argv
  selections = FLAGS.selections or [s for s in SELECTIONS if s != "verified" or FLAGS.verification]
  unknown = sorted(set(selections) - set(SELECTIONS))
  if unknown:
    raise app.UsageError(f"--selections takes some of {list(SELECTIONS)}; got {unknown}")
  tensor = storage.load(FLAGS.tensor or storage.default_path(tuple(FLAGS.vocab)))
  truth = storage.load(FLAGS.truth)
  fresh = storage.load(FLAGS.verification) if FLAGS.verification else None
  try:
    results, truth_alive = compare_selections(
      tensor, truth, selections, FLAGS.delta, verification=fresh
    )
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  for selection, result in results.items():
    picks = " ".join(f"{k} {p['held_out_alive']:.2f}" for k, p in result["pairs"].items())
    print(f"{selection:>10}: min {result['min']:.2f} mean {result['mean']:.3f} | {picks}")
  if FLAGS.plot:
    plot(results, truth_alive, tensor.vocabulary, FLAGS.plot)
    print(f"wrote {FLAGS.plot}")
  if FLAGS.json_out:
    utils.write_json(
      FLAGS.json_out,
      {
        "tensor": {"grid": list(tensor.shape[1:]), "seed": tensor.metadata.get("seed")},
        "truth": {"grid": list(truth.shape[1:]), "seed": truth.metadata.get("seed")},
        "delta": FLAGS.delta,
        "selections": results,
        "code_version": utils.code_version(),
      },
    )
    print(f"wrote {FLAGS.json_out}")


if __name__ == "__main__":
  app.run(main)
