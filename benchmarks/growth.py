r"""Growing the vocabulary one motion at a time: what each step costs, and that the pairs
that existed before stay as they were.

    python -m benchmarks.growth --out_dir=benchmarks/results/growth       # T+C to eight motions
    python -m benchmarks.growth --add=jump,pace,stand,sit,walk,pronk,out/clips/bound.npz \
        --templates_dir=my_templates --out_dir=benchmarks/results/growth  # to nine, the bound

From --start (default the shipped trot and canter tensor) each motion of --add joins in
turn (`tensor.growth.extend`, only the 2(k-1) pairs involving it simulated). Per step:
the pairs populated, their samples and seconds of population; the success rate of every
ordered pair through the unified controller (`tensor.success.evaluate_pairs`, in the groups
the pairs joined in, so that an old group's trials are the same as at the step before);
and whether the old pairs are unchanged: identical samples, identical picks (argmax Q per
pair) and so identical success. The templates' training is listed apart (their
checkpoints' hours). A rebuild from scratch at each size is measured (--measure_rebuild:
the whole vocabulary populated anew, as `tensor.build` does) or computed from the
extensions' seconds per pair; the result says which. Writes growth.json after every step
(each step's tensor under tensors/, resumed when run again) and growth.png: cumulative
population hours against vocabulary size, extending and rebuilding.
"""

import dataclasses
import os

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from absl import app, flags  # noqa: E402

from tmt_dmc import config as settings  # noqa: E402
from tmt_dmc import templates, utils  # noqa: E402
from tmt_dmc.tensor import growth, population, storage, success  # noqa: E402
from tmt_dmc.tensor.population import PopulationConfig  # noqa: E402
from tmt_dmc.tensor.quality import quality  # noqa: E402
from tmt_dmc.unified import UnifiedController  # noqa: E402

FLAGS = flags.FLAGS
DEFAULT_ADDED = ("jump", "pace", "stand", "sit", "walk", "pronk")


def define_flags():
  """Defined only when run as a program: the tests import `grow` and `plot`."""
  flags.DEFINE_string("start", None, "Tensor to grow from (default: the shipped trot_canter).")
  flags.DEFINE_list("add", list(DEFAULT_ADDED), "Motions to add, in turn: names or .npz clips.")
  flags.DEFINE_string("templates_dir", None, "Folder of your own templates (<motion>.pt).")
  flags.DEFINE_string("out_dir", os.path.join("out", "growth"), "Output folder.")
  flags.DEFINE_bool("evaluate", True, "Measure every ordered pair's success at each step.")
  flags.DEFINE_integer("trials", 200, "Trials per ordered pair.")
  flags.DEFINE_integer("seed", 0, "Seed of the trials.")
  flags.DEFINE_integer("num_worlds", 256, "Trials simulated together.")
  flags.DEFINE_bool("measure_rebuild", False, "Populate each size from scratch too, timed.")
  # How population runs (where, on how many threads): the samples' settings are --start's.
  settings.define_flags(PopulationConfig, exclude=tuple(growth.PROTOCOL_FLAGS))


def pair_key(pair):
  return f"{pair[0]}:{pair[1]}"


def picks(tables, pairs):
  """{"m:n": [i, j]}: the cell argmax Q of each pair (the paper's selection)."""
  out = {}
  for m, n in pairs:
    plane = tables.quality[tables.index(m), :, tables.index(n), :]
    out[pair_key((m, n))] = [int(v) for v in np.unravel_index(np.argmax(plane), plane.shape)]
  return out


def samples_unchanged(previous, tensor):
  """Whether `tensor` holds `previous`'s samples bit for bit (its sub-tensor of them)."""
  return storage.select(tensor, previous.vocabulary).fingerprint() == previous.fingerprint()


def _population_s(tensor):
  return float(tensor.metadata.get("population_wall_s", 0.0))


def _pairs_count(vocabulary):
  return len(vocabulary) * (len(vocabulary) - 1)


def _evaluate_groups(evaluate, tensor, templates_of, groups, previous_rates):
  """Success of every pair, group by group (a group: the pairs one step added); the old
  groups' too, to compare with `previous_rates`. Returns (rates, old groups unchanged)."""
  chosen = {name: templates_of[name] for name in tensor.vocabulary}
  controller = UnifiedController(chosen, tensor)
  rates = {}
  for group in groups:
    rows = evaluate(controller, tensor.vocabulary, group)
    rates.update({key: row["success_rate"] for key, row in rows.items()})
  old = [key for key in previous_rates]
  unchanged = all(rates[key] == previous_rates[key] for key in old) if old else None
  return rates, unchanged


def grow(templates_of, start, added, config, out_dir=None, evaluate=None, rebuild=None):
  """Grows `start` by each motion of `added` in turn; returns the benchmark's result.

  templates_of: {motion: template} of every motion of `start` and `added`. config: how
  population runs (`growth.extend`'s). evaluate(controller, vocabulary, pairs) -> {"m:n":
  {"success_rate": ...}} (e.g. `success.evaluate_pairs`), or None to skip. rebuild(
  vocabulary) -> seconds of a population from scratch, or None to compute it from the
  extensions' seconds per pair. Writes growth.json (after every step) and the step's
  tensor under out_dir when given.
  """
  tensor = start
  groups = [[tuple(p) for p in start.pairs()]]
  tables = quality(tensor)
  rates, _ = (
    _evaluate_groups(evaluate, tensor, templates_of, groups, {}) if evaluate else ({}, None)
  )
  base_s = _population_s(start)
  rows = [_row(start, None, base_s, base_s, rates)]
  result = {"start": list(start.vocabulary), "steps": rows, "templates": _training(templates_of)}
  for motion in added:
    previous, previous_tables, previous_rates = tensor, tables, rates
    path = None
    if out_dir:
      vocabulary = "_".join(previous.vocabulary + (motion,))
      path = os.path.join(out_dir, "tensors", f"{vocabulary}.npz")
    tensor = growth.extend(templates_of, previous, add=(motion,), config=config, path=path)
    step = tensor.metadata[growth.GROWTH][-1]
    groups.append(growth.new_pairs(tensor.vocabulary, (motion,)))
    tables = quality(tensor)
    old_pairs = [tuple(p) for p in previous.pairs()]
    rates, success_same = ({}, None)
    if evaluate:
      rates, success_same = _evaluate_groups(evaluate, tensor, templates_of, groups, previous_rates)
    rebuild_s = rebuild(tensor.vocabulary) if rebuild else None
    row = _row(tensor, step, step["population_wall_s"], rebuild_s, rates)
    row["old_pairs_unchanged"] = {
      "samples": samples_unchanged(previous, tensor),
      "picks": picks(tables, old_pairs) == picks(previous_tables, old_pairs),
      "success": success_same,
    }
    rows.append(row)
    _cumulate(result, measured=rebuild is not None)
    if out_dir:
      utils.write_json(os.path.join(out_dir, "growth.json"), result)
  _cumulate(result, measured=rebuild is not None)
  return result


def _row(tensor, step, population_s, rebuild_s, rates):
  return {
    "vocabulary": list(tensor.vocabulary),
    "added": step["added"] if step else [],
    "pairs_populated": step["pairs"] if step else _pairs_count(tensor.vocabulary),
    "samples": step["samples"] if step else int(tensor.filled.sum()),
    "population_hours": population_s / 3600.0,
    "rebuild_hours": None if rebuild_s is None else rebuild_s / 3600.0,
    "success": rates,
  }


def _cumulate(result, measured):
  """Each step's cumulative population hours, extending and rebuilding at every size; a
  rebuild not measured is the pairs of its size at the extensions' mean hours per pair."""
  rows = result["steps"]
  per_pair = [row["population_hours"] / row["pairs_populated"] for row in rows]
  hours_per_pair = float(np.mean(per_pair))
  extending = rebuilding = 0.0
  for row in rows:
    if not measured or row["rebuild_hours"] is None:
      row["rebuild_hours"] = hours_per_pair * _pairs_count(row["vocabulary"])
    extending += row["population_hours"]
    rebuilding += row["rebuild_hours"] if row["added"] else row["population_hours"]
    row["cumulative_hours"] = {"extending": extending, "rebuilding": rebuilding}
  result["rebuild_cost"] = (
    "measured: each size populated from scratch"
    if measured
    else f"computed: the pairs of each size at {hours_per_pair * 3600:.1f} s a pair, the mean "
    "of the start's and the extensions' seconds per pair"
  )


def _training(templates_of):
  """Each template's training hours, from its checkpoint (None where not recorded)."""
  return {
    name: (getattr(template, "metadata", None) or {}).get("wall_hours")
    for name, template in templates_of.items()
  }


def plot(result, path):
  """Cumulative population hours against vocabulary size, extending and rebuilding."""
  rows = result["steps"]
  sizes = [len(row["vocabulary"]) for row in rows]
  figure, axis = plt.subplots(figsize=(6, 4))
  for key, label in (("extending", "TMT, extending"), ("rebuilding", "TMT, rebuilding")):
    hours = [row["cumulative_hours"][key] for row in rows]
    axis.plot(sizes, hours, marker="o", label=label)
  axis.set_xlabel("motions in the vocabulary")
  axis.set_ylabel("cumulative population hours")
  axis.set_title(f"growing from {'+'.join(result['start'])} ({result['rebuild_cost'][:8]} rebuild)")
  axis.grid(alpha=0.3)
  axis.legend()
  figure.tight_layout()
  with utils.atomic_path(path) as tmp:
    figure.savefig(tmp, format="png")
  plt.close(figure)


def main(argv):
  del argv
  torch.set_num_threads(1)
  for name in ("trials", "num_worlds"):
    utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  utils.check_writable(FLAGS.out_dir, "--out_dir", folder=True, error=app.UsageError)
  path = FLAGS.start or storage.default_path(("trot", "canter"))
  try:
    header = storage.read_header(path)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(f"--start: {error}") from error
  names, loaded = templates.vocabulary_from_flag(
    header["vocabulary"] + FLAGS.add, FLAGS.templates_dir, "--add"
  )
  added = names[len(header["vocabulary"]) :]
  start = storage.load(
    path, expected_templates=storage.template_hashes(loaded, header["vocabulary"])
  )
  config = settings.from_flags(PopulationConfig)

  def evaluate(controller, vocabulary, pairs):
    return success.evaluate_pairs(
      controller,
      vocabulary,
      pairs=pairs,
      trials=FLAGS.trials,
      seed=FLAGS.seed,
      num_worlds=FLAGS.num_worlds,
      num_threads=config.num_threads,
    )

  def rebuild(vocabulary):
    fresh = dataclasses.replace(config, **growth.protocol(start), resume=False)
    chosen = {name: loaded[name] for name in vocabulary}
    return _population_s(population.populate(chosen, vocabulary, fresh))

  result = grow(
    loaded,
    start,
    added,
    config,
    out_dir=FLAGS.out_dir,
    evaluate=evaluate if FLAGS.evaluate else None,
    rebuild=rebuild if FLAGS.measure_rebuild else None,
  )
  result["settings"] = {
    "start": os.path.relpath(path),
    "trials": FLAGS.trials,
    "seed": FLAGS.seed,
    "code_version": utils.code_version(),
  }
  utils.write_json(os.path.join(FLAGS.out_dir, "growth.json"), result)
  plot(result, os.path.join(FLAGS.out_dir, "growth.png"))
  for row in result["steps"]:
    print(
      f"{len(row['vocabulary'])} motions (+{','.join(row['added']) or 'start'}): "
      f"{row['pairs_populated']} pairs, {row['samples']} samples, "
      f"{row['population_hours'] * 60:.1f} min; cumulative {row['cumulative_hours']}"
    )


if __name__ == "__main__":
  define_flags()
  app.run(main)
