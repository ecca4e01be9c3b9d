r"""Table 1's budget curve: the trained strategies' success as their training samples grow.

    python -m benchmarks.budget_curve --runs_dir=runs/compare \
        --out=benchmarks/results/compare          # hours; a rerun resumes the training
    python -m benchmarks.budget_curve --notrain --runs_dir=runs/compare \
        --out=benchmarks/results/compare          # only evaluate the snapshots there so far

Motion Imitation and the Gating Network train, at every vocabulary step, on as many samples
as the templates of that step took together (`benchmarks.compare --budget_of_templates`):
one run per strategy and step, whose learning rate anneals over that whole budget, keeping
its checkpoint as it was on passing each of `--points` samples (`snapshot_<samples>.pt`).
Each snapshot, and the final checkpoint once the budget is spent, is evaluated with Table
1's protocol (`success.evaluate_pairs`, the templates' steady state as the stability
thresholds) and kept in `<out>/budget_curve.json`: a rerun evaluates only what is new.
`<out>/budget_curve.md` and `.png` show the curve beside the Value Function and TMT at
their own cost (`<out>/compare.json`, where it is there). The final checkpoints are the ones
`benchmarks.compare --budget_of_templates --runs_dir=...` then reports as Table 1.
"""

import glob
import json
import os
import re

import numpy as np
import torch
from absl import app, flags

from benchmarks import compare
from tmt_dmc import templates, utils
from tmt_dmc.baselines import gating, motion_imitation
from tmt_dmc.templates import checkpoint
from tmt_dmc.tensor import storage, transitions

FLAGS = flags.FLAGS
TRAINED = ("imitation", "gating")
POINTS = (1_500_000, 5_000_000, 15_000_000)


def define_flags():
  flags.DEFINE_list("strategies", list(TRAINED), f"Trained strategies, of {', '.join(TRAINED)}.")
  flags.DEFINE_list(
    "vocab_schedule", ["trot+canter", "trot+canter+jump"], "Growing vocabularies, '+'-joined."
  )
  flags.DEFINE_list("points", [str(p) for p in POINTS], "Samples at which to keep snapshots.")
  flags.DEFINE_integer("trials", 200, "Trials per ordered pair.")
  flags.DEFINE_integer("seed", 0, "Seed of the training and of the evaluation.")
  flags.DEFINE_float(
    "budget_hours", 48.0, "Wall-clock cap per strategy and step (the samples should bind)."
  )
  flags.DEFINE_string("runs_dir", "runs/compare", "Folder of the runs' checkpoints.")
  flags.DEFINE_string("out", "out/compare", "Folder of budget_curve.{json,md,png}.")
  flags.DEFINE_bool("train", True, "Train (or resume) the runs first; else only evaluate.")
  flags.DEFINE_integer("threads", None, "Physics threads (default: every core).")
  flags.DEFINE_bool("progress", True, "Progress bars.")


def settings_from_flags():
  unknown = [s for s in FLAGS.strategies if s not in TRAINED]
  if unknown:
    raise app.UsageError(f"unknown strategies {unknown}; valid: {', '.join(TRAINED)}")
  try:
    points = tuple(sorted({int(float(p)) for p in FLAGS.points}))
    settings = compare.Settings(
      strategies=compare.parse_strategies(FLAGS.strategies),
      schedule=compare.parse_schedule(FLAGS.vocab_schedule),
      trials=FLAGS.trials,
      seed=FLAGS.seed,
      budget_hours=FLAGS.budget_hours,
      budget_of_templates=True,
      out=FLAGS.out,
      runs_dir=FLAGS.runs_dir,
      snapshots=points,
      threads=FLAGS.threads,
      progress=FLAGS.progress,
    )
    compare.check_settings(settings, prefix="--")
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  return settings


def checkpoints_of(settings, loaded, strategy, vocabulary):
  """[(samples, path)] of a run's snapshots, and of its final checkpoint once the step's
  budget is spent (an unfinished run's latest weights are no point of the curve)."""
  run_dir = compare.run_folder(settings, strategy, vocabulary)
  found = []
  for path in glob.glob(os.path.join(run_dir, "snapshot_*.pt")):
    found.append((int(re.search(r"snapshot_(\d+)\.pt$", path).group(1)), path))
  final = os.path.join(run_dir, "checkpoint.pt")
  if os.path.exists(final):
    samples = checkpoint.load(final)["metadata"]["samples"]
    if samples >= compare.step_budget_frames(settings, loaded, vocabulary):
      found.append((int(samples), final))
  return sorted(found)


def _controller(strategy, payload, loaded, seed):
  if strategy == "imitation":
    return motion_imitation.controller(payload, seed=seed)
  return gating.controller(payload, loaded, seed=seed)


def evaluate_point(settings, loaded, steady, strategy, vocabulary, path):
  """One checkpoint's row of the curve: its samples, hours and every pair's success."""
  payload = checkpoint.load(path)
  threads = settings.threads or utils.available_cores()
  label = f"{strategy} {compare.vocabulary_label(vocabulary)} at {os.path.basename(path)}"
  cells = compare._evaluate_step(
    _controller(strategy, payload, loaded, settings.seed),
    vocabulary,
    settings,
    steady,
    threads,
    strategy,
    os.path.dirname(path),
    label,
    compare.step_budget_frames(settings, loaded, vocabulary),
  )
  rates = [c["success_rate"] for c in cells.values() if c["success_rate"] is not None]
  return {
    "samples": int(payload["metadata"]["samples"]),
    "wall_hours": float(payload["metadata"]["wall_hours"]),
    "checkpoint": path,
    "mean_success": float(np.mean(rates)) if rates else None,
    "pairs": cells,
  }


def _load_curve(path, settings, template_hashes):
  """The curve so far (budget_curve.json), or a new one; rows of another seed, trial count
  or templates (whose steady states the success test reads, and which the gate runs) are
  not this curve's and are dropped."""
  identity = {"seed": settings.seed, "trials": settings.trials, "templates": template_hashes}
  if os.path.exists(path):
    with open(path) as file:
      curve = json.load(file)
    if all(curve.get(key) == value for key, value in identity.items()):
      return curve
  return {**identity, "points": {}}


def run(settings, train=True):
  """Trains (unless `train` is false), evaluates every new point and writes the outputs."""
  torch.set_num_threads(1)
  union = tuple(dict.fromkeys(m for v in settings.schedule for m in v))
  loaded = {name: templates.load(name) for name in union}
  if train:
    for vocabulary in settings.schedule:
      for strategy in settings.strategies:
        stage = f"{strategy} {compare.vocabulary_label(vocabulary)}"
        compare._train(strategy, vocabulary, loaded, settings, stage)
  os.makedirs(settings.out, exist_ok=True)
  path = os.path.join(settings.out, "budget_curve.json")
  curve = _load_curve(path, settings, storage.template_hashes(loaded))
  curve["commit"] = utils.code_version()
  steady = None
  for vocabulary in settings.schedule:
    for strategy in settings.strategies:
      rows = curve["points"].setdefault(strategy, {}).setdefault(compare.step_key(vocabulary), {})
      for samples, where in checkpoints_of(settings, loaded, strategy, vocabulary):
        if str(samples) in rows:
          continue
        if steady is None:  # Table 1's thresholds, measured once and only when needed
          threads = settings.threads or utils.available_cores()
          steady = transitions.steady_state(
            loaded,
            union,
            num_worlds=settings.steady_worlds,
            seed=settings.seed,
            num_threads=threads,
          )
        rows[str(samples)] = evaluate_point(settings, loaded, steady, strategy, vocabulary, where)
        utils.write_json(path, curve)
  utils.write_json(path, curve)
  references = _references(settings)
  with utils.atomic_write(os.path.join(settings.out, "budget_curve.md"), "w") as file:
    file.write(markdown(curve, settings, references))
  plot(curve, settings, references, os.path.join(settings.out, "budget_curve.png"))
  return curve


def _references(settings):
  """{strategy: {step: (samples, mean success)}} of the Value Function and TMT, from
  <out>/compare.json of the same seed (empty where it is missing)."""
  path = os.path.join(settings.out, "compare.json")
  if not os.path.exists(path):
    return {}
  with open(path) as file:
    table = json.load(file)
  if table.get("settings", {}).get("seed") != settings.seed:
    return {}
  out = {}
  for strategy in ("value_function", "tmt"):
    for step, row in table.get("results", {}).get(strategy, {}).items():
      rates = [c["success_rate"] for c in row["pairs"].values() if c["success_rate"] is not None]
      if rates:
        out.setdefault(strategy, {})[step] = (row["samples"], float(np.mean(rates)))
  return out


def markdown(curve, settings, references):
  lines = [
    "# Table 1's budget curve",
    "",
    f"Commit {curve['commit']}; seed {settings.seed}, {settings.trials} trials per ordered "
    "pair. Each trained strategy's run at each step spends the samples the templates of "
    "that step's vocabulary took together, its learning rate annealed over all of them; a "
    "row is that run as it was on passing the samples shown. Success: the mean over the "
    "step's ordered pairs (each pair's in the last column). Hours: the run's own wall-clock hours.",
    "",
    "| strategy | motions | samples | hours | mean success | pairs |",
    "| --- | --- | --- | --- | --- | --- |",
  ]
  for strategy, steps in curve["points"].items():
    for step, rows in steps.items():
      label = compare.vocabulary_label(step.split("+"))
      for _, row in sorted(rows.items(), key=lambda item: int(item[0])):
        pairs = ", ".join(
          f"{compare._pair_label(p)} {compare._rate(c['success_rate'])}"
          for p, c in row["pairs"].items()
        )
        mean = "-" if row["mean_success"] is None else f"{row['mean_success']:.3f}"
        lines.append(
          f"| {compare.TITLES[strategy]} | {label} | {row['samples']:.3g} | "
          f"{row['wall_hours']:.2f} | {mean} | {pairs} |"
        )
  for strategy, steps in references.items():
    for step, (samples, mean) in steps.items():
      label = compare.vocabulary_label(step.split("+"))
      lines.append(
        f"| {compare.TITLES[strategy]} (Table 1) | {label} | {samples:.3g} | | {mean:.3f} | |"
      )
  return "\n".join(lines) + "\n"


def plot(curve, settings, references, path):
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import matplotlib.ticker

  steps = [compare.step_key(v) for v in settings.schedule]
  figure, axes = plt.subplots(1, len(steps), figsize=(4.5 * len(steps), 4), squeeze=False)
  palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
  colors = {s: palette[i % len(palette)] for i, s in enumerate(compare.STRATEGIES)}
  for axis, step in zip(axes[0], steps, strict=True):
    for strategy, by_step in curve["points"].items():
      rows = sorted(by_step.get(step, {}).values(), key=lambda r: r["samples"])
      if rows:
        x = [r["samples"] for r in rows]
        y = [np.nan if r["mean_success"] is None else r["mean_success"] for r in rows]
        axis.plot(x, y, "o-", color=colors[strategy], label=compare.TITLES[strategy])
    for strategy, by_step in references.items():
      if step in by_step:
        samples, mean = by_step[step]
        axis.scatter(
          [samples],
          [mean],
          marker="*",
          s=120,
          color=colors[strategy],
          label=f"{compare.TITLES[strategy]} (templates' samples)",
          zorder=3,
        )
    axis.set_xscale("log")
    axis.set_xlim(1e6, 2e8)  # one scale for every step: 1.5e6 samples to the full budgets
    axis.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axis.set_ylim(0, 1.05)
    axis.set_xlabel("training samples")
    axis.set_ylabel("mean transition success")
    axis.set_title(compare.vocabulary_label(step.split("+")))
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7, loc="lower right")
  figure.suptitle(f"Success against training samples, seed {settings.seed}", fontsize=10)
  figure.tight_layout()
  figure.savefig(path, dpi=110)
  plt.close(figure)


def main(argv):
  del argv
  settings = settings_from_flags()
  curve = run(settings, train=FLAGS.train)
  print(markdown(curve, settings, _references(settings)))


if __name__ == "__main__":
  define_flags()
  app.run(main)
