"""Success rate of every ordered transition of a vocabulary, through the unified controller.

    python -m tmt_dmc.tensor.evaluate --vocab=trot,canter,jump --trials=200 --seed=0 \
        --selection=quality --json_out=out/transitions.json

`--selection` picks how the switch timing is chosen: `quality` (argmax Q), `outcome`
(argmax Γ alone), `stability` (argmax ψ alone), or `random` (switch at once, at a random
destination phase): the paper's ablation; `cautious` and `verified` (argmax Q with the best
cells re-measured on fresh samples, `--verification`, made by `tmt_dmc.tensor.verify`) go
beyond it; `value` is the Value Function strategy (the
destination template's V(s, omega) decides, no tensor). The protocol is
`tmt_dmc.tensor.success`'s.
"""

import json
import os

import torch
from absl import app, flags

from tmt_dmc import config as settings
from tmt_dmc import templates, utils
from tmt_dmc.tensor import resampling, storage, success, transitions
from tmt_dmc.tensor.quality import SELECTIONS as TABLE_SELECTIONS
from tmt_dmc.tensor.quality import quality as compute_quality
from tmt_dmc.unified import UnifiedController, UnifiedOptions

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "vocab", ["trot", "canter", "jump"], "Motions of the vocabulary: names or .npz clip paths."
)
flags.DEFINE_string(
  "templates_dir", None, "Folder of your own templates (<motion>.pt); others are the shipped ones."
)
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for --vocab).")
flags.DEFINE_integer("trials", 200, "Trials per ordered pair.")
flags.DEFINE_integer("seed", 0, "Seed of the trials and of the controller's own draws.")
flags.DEFINE_list("preferences", None, success.PREFERENCES_HELP)
flags.DEFINE_integer("num_worlds", 256, "Trials simulated together.")
flags.DEFINE_list("pairs", None, "Ordered pairs source:destination (default: every pair).")
flags.DEFINE_string(
  "route_reliability",
  None,
  "--route: rate routes by the success rates of this tensor.evaluate JSON (measure them "
  "with another --seed) instead of the tensor's alive fractions.",
)
flags.DEFINE_float(
  "delta",
  None,
  "Stability psi's neighbourhood half-width as a phase fraction (default: one cell either side).",
)
flags.DEFINE_string(
  "verification",
  None,
  "--selection=verified: the verification file (default: the tensor's, <tensor>_verified.npz).",
)
# The controller's options, from the fields of `UnifiedOptions` (--seed above seeds both the
# trials and the controller).
settings.define_flags(UnifiedOptions, exclude=("seed",))
flags.DEFINE_integer(
  "steady_speed_bins",
  transitions.STEADY_SPEED_BINS,
  "Measure each destination's 'stable' thresholds in this many bins of its speed range.",
)
flags.DEFINE_string("json_out", None, "Where to write the results.")


def _pairs_flag(vocabulary):
  try:
    return success.parse_pairs(FLAGS.pairs, vocabulary)
  except ValueError as error:
    raise app.UsageError(str(error)) from error


def check_flags():
  """The flags checked before any work (naming each and its range); returns the vocabulary
  and its templates."""
  names, loaded = templates.vocabulary_from_flag(FLAGS.vocab, FLAGS.templates_dir)
  vocabulary = storage.check_vocabulary(names, "--vocab", error=app.UsageError)
  usage = {"error": app.UsageError}
  for name in ("trials", "num_worlds", "steady_speed_bins"):
    utils.check_count(f"--{name}", FLAGS[name].value, **usage)
  utils.check_count("--seed", FLAGS.seed, minimum=0, **usage)
  utils.check_count("--speed_reach", FLAGS.speed_reach, minimum=0, **usage)
  if FLAGS.speed_bins is not None:
    utils.check_count("--speed_bins", FLAGS.speed_bins, **usage)
  utils.check_finite("--max_wait_s", FLAGS.max_wait_s, low=0.0, **usage)
  utils.check_finite("--speed_outside", FLAGS.speed_outside, 0.0, 1.0, **usage)
  for name in ("route_max_s", "speed_ramp"):
    utils.check_finite(f"--{name}", FLAGS[name].value, 0.0, low_open=True, none=True, **usage)
  utils.check_finite("--delta", FLAGS.delta, 0.0, 1.0, high_open=True, none=True, **usage)
  utils.check_finite("--value_threshold", FLAGS.value_threshold, none=True, **usage)
  utils.check_finite("--value_ratio", FLAGS.value_ratio, 0.0, 1.0, **usage)
  utils.check_finite("--alive_threshold", FLAGS.alive_threshold, 0.0, 1.0, none=True, **usage)
  if FLAGS.json_out:
    utils.check_writable(FLAGS.json_out, "--json_out", **usage)
  return vocabulary, loaded


def _inputs(vocabulary, loaded):
  """(tensor, verification, its path, tables, options) the flags ask for, each checked:
  a usage error names what is missing or wrong, and the command that makes it."""
  tensor = fresh = fresh_path = tables = reliability = None
  if FLAGS.selection not in ("random", "value"):
    path = FLAGS.tensor or storage.default_path(vocabulary)
    try:
      tensor = storage.load_for(loaded, path)
    except (FileNotFoundError, ValueError) as error:  # absent, stale or broken: what to run
      raise app.UsageError(str(error)) from error
  if FLAGS.speed_bins is not None and (FLAGS.delta is not None or FLAGS.selection == "verified"):
    raise app.UsageError("--speed_bins takes neither --delta nor --selection=verified")
  if FLAGS.selection == "verified":
    fresh_path = FLAGS.verification or resampling.path_for(path)
    if not os.path.exists(fresh_path):
      raise app.UsageError(
        f"no verification at {fresh_path}; make it with python -m tmt_dmc.tensor.verify "
        f"--vocab={','.join(vocabulary)}" + (f" --tensor={path}" if FLAGS.tensor else "")
      )
    fresh = storage.load(fresh_path, expected_templates=storage.template_hashes(loaded))
  try:
    if FLAGS.route_reliability:
      reliability = success.load_reliability(FLAGS.route_reliability, vocabulary)
    preferences = success.parse_preferences(FLAGS.preferences)
    if FLAGS.selection in TABLE_SELECTIONS:
      tables = compute_quality(
        tensor,
        preferences,
        delta=FLAGS.delta,
        verification=fresh,
        alpha=FLAGS.alpha,
        variance_over=FLAGS.variance_over,
      )
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  # The speed bins' tables are computed with the preferences too.
  options = settings.from_flags(
    UnifiedOptions, preferences=preferences, route_reliability=reliability
  )
  return tensor, fresh, fresh_path, tables, options


# The flags a result records beside its figures, as given.
RECORDED_FLAGS = (
  "selection",
  "route",
  "route_max_s",
  "route_reliability",
  "delta",
  "preferences",
  "verification",
  "speed_ramp",
  "nearest_phase",
  "speed_bins",
  "speed_reach",
  "speed_outside",
  "alpha",
  "variance_over",
  "alive_threshold",
  "value_threshold",
  "value_ratio",
  "max_wait_s",
  "trials",
  "seed",
  "steady_speed_bins",
)


def main(argv):
  del argv
  vocabulary, loaded = check_flags()
  torch.set_num_threads(1)
  tensor, fresh, fresh_path, tables, options = _inputs(vocabulary, loaded)
  controller = UnifiedController(loaded, tensor, options, tables=tables)
  pairs = success.evaluate_pairs(
    controller,
    vocabulary,
    pairs=_pairs_flag(vocabulary),
    trials=FLAGS.trials,
    seed=FLAGS.seed,
    num_worlds=FLAGS.num_worlds,
    steady_speed_bins=FLAGS.steady_speed_bins,
  )
  result = {name: getattr(FLAGS, name) for name in RECORDED_FLAGS}
  result["preferences"] = FLAGS.preferences and [float(w) for w in FLAGS.preferences]
  result["verification"] = os.path.relpath(fresh_path) if fresh is not None else None
  result["success"] = {pair: row["success_rate"] for pair, row in pairs.items()}
  result["details"] = pairs
  result["templates"] = {n: t.content_hash for n, t in loaded.items()}
  print(json.dumps(result, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
