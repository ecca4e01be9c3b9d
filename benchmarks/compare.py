r"""The paper's Table 1: training cost and transition success of four strategies.

    python -m benchmarks.compare --strategies=imitation,gating,value_function,tmt \
        --vocab_schedule=trot+canter,trot+canter+jump --trials=200 --seed=0 \
        --budget_hours=0.12 --out=benchmarks/results/compare   # the committed results
    python -m benchmarks.compare --quick      # end to end in minutes, into out/compare

For each vocabulary step it trains what each strategy needs (`imitation`: one policy on
the stitched clip, re-trained from scratch; `gating`: a gate over the frozen templates,
re-trained; `value_function` and `tmt`: nothing, the shipped templates and tensors), each
trained strategy for `--budget_hours` of wall-clock time per step (resumable: a rerun with
the same `--out` continues or reuses the checkpoints). Costs are CUMULATIVE over the
steps: every training run so far, plus the templates' own training (their checkpoints'
hours) for every strategy that uses templates, plus the tensors' population for TMT.
Then every ordered transition's success rate is measured with
`tmt_dmc.tensor.success.evaluate_pairs`, with one set of stability thresholds
(`transitions.steady_state` of the templates, computed once) shared by all strategies.

Writes `<out>/compare.json` (every cell with its seed, commit, budget and trials),
`<out>/compare.md` (the table beside the paper's numbers, and forgetting: each step's
pairs of the previous vocabulary before and after the new motion joined) and
`<out>/compare.png` (bars: ours; black ticks: the paper's).

`--eval_seed=S` evaluates on seed S's trials what `--seed` trained (the same checkpoints
under `<out>/runs/`, reused), into `<out>/compare_seedS.{json,md,png}`: the held-out
seeds of `docs/benchmarks.md`.
"""

import dataclasses
import itertools
import json
import os
import platform
import time

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import motions, templates, utils
from tmt_dmc.baselines import (
  STRATEGIES,
  TRAINED,
  common,
  gating,
  motion_imitation,
  tmt,
  value_function,
)
from tmt_dmc.templates import checkpoint as template_checkpoint
from tmt_dmc.tensor import storage, success, transitions

FLAGS = flags.FLAGS


def define_flags():
  """The command line's flags: defined only when this module runs as a program, so that
  importing it (the tests do) does not clash with other absl programs' flags."""
  flags.DEFINE_list("strategies", list(STRATEGIES), f"Strategies, of {', '.join(STRATEGIES)}.")
  flags.DEFINE_list(
    "vocab_schedule", ["trot+canter", "trot+canter+jump"], "Growing vocabularies, '+'-joined."
  )
  flags.DEFINE_integer("trials", 200, "Trials per ordered pair.")
  flags.DEFINE_integer("seed", 0, "Seed of training (and of evaluation, unless --eval_seed).")
  flags.DEFINE_integer(
    "eval_seed",
    None,
    "Seed of the evaluation trials and the stability thresholds (default: --seed); another "
    "seed writes <out>/compare_seed<S>.* and reuses --seed's checkpoints.",
  )
  flags.DEFINE_float("budget_hours", 0.12, "Wall-clock training per trained strategy per step.")
  flags.DEFINE_integer("budget_frames", None, "Optional cap on training samples per step.")
  flags.DEFINE_bool(
    "budget_of_templates",
    False,
    "Train each trained strategy at each step on as many samples as the templates of that "
    "step's vocabulary took together (their checkpoints' metadata); pair it with a "
    "--budget_hours that does not bind first.",
  )
  flags.DEFINE_string(
    "runs_dir", None, "Folder of the trained strategies' checkpoints (default: <out>/runs)."
  )
  flags.DEFINE_string(
    "out",
    "out/compare",
    "Output folder (runs/ holds checkpoints); the committed results are benchmarks/results/"
    "compare, named explicitly.",
  )
  flags.DEFINE_bool("quick", False, "Tiny settings (unless given explicitly): minutes end to end.")
  flags.DEFINE_integer("num_worlds", 256, "Evaluation worlds simulated together.")
  flags.DEFINE_integer("train_worlds", 256, "Training worlds (PPO).")
  flags.DEFINE_integer("steps_per_batch", 32, "PPO control steps per world per iteration.")
  flags.DEFINE_integer("minibatch", 2048, "PPO minibatch.")
  flags.DEFINE_list("hidden", ["256", "256"], "Hidden layers of the trained networks.")
  flags.DEFINE_integer("steady_worlds", 64, "Worlds measuring the templates' steady state.")
  flags.DEFINE_integer(
    "threads", None, "Physics threads (default: every core this process may use)."
  )
  flags.DEFINE_float(
    "settle_s", 3.0, "Success protocol: seconds the destination has to become stable."
  )
  flags.DEFINE_float("hold_s", 5.0, "Success protocol: seconds it must then stay up.")
  flags.DEFINE_bool("progress", True, "Progress bars.")
  flags.DEFINE_string(
    "replot", None, "Only redraw compare.png beside this compare.json (no training, seconds)."
  )


# --quick: what it sets, unless the flag is given on the command line.
QUICK = {
  "trials": 8,
  "budget_hours": 0.01,
  "num_worlds": 48,
  "train_worlds": 32,
  "steps_per_batch": 16,
  "minibatch": 256,
  "hidden": ["64", "64"],
  "steady_worlds": 16,
}

ABBREVIATIONS = {"trot": "T", "canter": "C", "jump": "J"}
_PAIRS_TCJ = ("trot:canter", "trot:jump", "canter:trot", "canter:jump", "jump:trot", "jump:canter")


def _paper(hours_tc, tc, hours_tcj, tcj):
  return {
    "trot+canter": {"hours": hours_tc, "success": {"trot:canter": tc[0], "canter:trot": tc[1]}},
    "trot+canter+jump": {"hours": hours_tcj, "success": dict(zip(_PAIRS_TCJ, tcj, strict=True))},
  }


# Soeseno et al. 2021, Table 1: hours of training, and success per ordered transition.
PAPER = {
  "imitation": _paper(155.96, (0.69, 0.94), 300.00, (0.16, 0.0, 0.34, 0.0, 0.56, 0.14)),
  "gating": _paper(71.21, (1.00, 0.83), 125.26, (0.90, 0.82, 0.57, 0.88, 0.51, 0.74)),
  "value_function": _paper(47.49, (0.74, 0.38), 62.03, (0.74, 0.72, 0.38, 0.50, 0.49, 0.45)),
  "tmt": _paper(52.07, (1.00, 0.95), 68.91, (1.00, 0.96, 0.95, 0.94, 0.96, 0.91)),
}
TITLES = {
  "imitation": "Motion Imitation",
  "gating": "Gating Network",
  "value_function": "Value Function",
  "tmt": "TMT",
}


@dataclasses.dataclass
class Settings:
  strategies: tuple = STRATEGIES
  schedule: tuple = (("trot", "canter"), ("trot", "canter", "jump"))
  trials: int = 200
  seed: int = 0
  eval_seed: int | None = None  # the evaluation's seed; None: `seed`
  budget_hours: float = 0.12
  budget_frames: int | None = None
  # Each step's samples: the templates of its vocabulary together (`step_budget_frames`).
  budget_of_templates: bool = False
  out: str = "out/compare"
  runs_dir: str | None = None  # the trained strategies' checkpoints; None: <out>/runs
  snapshots: tuple = ()  # samples at which training keeps a copy (`benchmarks.budget_curve`)
  num_worlds: int = 256
  train_worlds: int = 256
  steps_per_batch: int = 32
  minibatch: int = 2048
  hidden: tuple = (256, 256)
  steady_worlds: int = 64
  threads: int | None = None
  progress: bool = True
  # Evaluation protocol (evaluate_pairs' defaults; --settle_s and --hold_s shorten it).
  warmup_s: float = 1.0
  settle_s: float = 3.0
  hold_s: float = 5.0


def parse_strategies(names):
  names = [n.strip() for n in names if n.strip()]
  if not names:
    raise ValueError(f"no strategies given; choose from {', '.join(STRATEGIES)}")
  unknown = [n for n in names if n not in STRATEGIES]
  if unknown:
    raise ValueError(f"unknown strategies {unknown}; valid: {', '.join(STRATEGIES)}")
  if len(set(names)) != len(names):
    raise ValueError(f"a strategy is listed twice: {names}")
  return tuple(names)


def parse_schedule(steps):
  """('trot+canter', 'trot+canter+jump') -> (('trot', 'canter'), ('trot', 'canter', 'jump'))."""
  schedule = []
  for text in steps:
    vocabulary = tuple(m.strip() for m in str(text).split("+") if m.strip())
    unknown = [m for m in vocabulary if m not in motions.names()]
    if unknown:
      raise ValueError(
        f"vocabulary step {text!r} has unknown motions {unknown}; "
        f"valid: {', '.join(motions.names())}"
      )
    try:
      common.check_vocabulary(vocabulary)
    except ValueError as error:
      raise ValueError(f"vocabulary step {text!r}: {error}") from error
    if schedule and not (set(schedule[-1]) < set(vocabulary)):
      raise ValueError(
        f"the schedule must grow: step {text!r} does not hold every motion of "
        f"{'+'.join(schedule[-1])!r} plus at least one more"
      )
    schedule.append(vocabulary)
  if not schedule:
    raise ValueError("the vocabulary schedule is empty")
  return tuple(schedule)


def step_key(vocabulary):
  return "+".join(vocabulary)


def pairs_of(vocabulary):
  return [f"{m}:{n}" for m, n in itertools.permutations(vocabulary, 2)]


COUNTS = ("trials", "num_worlds", "train_worlds", "steps_per_batch", "minibatch", "steady_worlds")


def check_settings(settings, prefix="", error=ValueError):
  """Raises `error` naming the setting (`prefix` + name: "--" for the flags) for a count
  below 1, a budget that is not a finite number of hours > 0, or an output folder that
  cannot be written: before any training, not after the first step."""
  for name in COUNTS:
    utils.check_count(prefix + name, getattr(settings, name), error=error)
  utils.check_count(prefix + "seed", settings.seed, minimum=0, error=error)
  if settings.eval_seed is not None:
    utils.check_count(prefix + "eval_seed", settings.eval_seed, minimum=0, error=error)
  for name in ("budget_frames", "threads"):
    if getattr(settings, name) is not None:
      utils.check_count(prefix + name, getattr(settings, name), error=error)
  utils.check_finite(
    prefix + "budget_hours", settings.budget_hours, 0.0, low_open=True, error=error
  )
  for size in settings.hidden:
    utils.check_count(prefix + "hidden", int(size), error=error)
  for name in ("settle_s", "hold_s"):
    utils.check_finite(prefix + name, getattr(settings, name), 0.0, low_open=True, error=error)
  if settings.budget_of_templates and settings.budget_frames is not None:
    raise error(
      f"{prefix}budget_of_templates sets each step's samples; leave {prefix}budget_frames out"
    )
  for samples in settings.snapshots:
    utils.check_count(prefix + "snapshots", samples, error=error)
  utils.check_writable(settings.out, prefix + "out", folder=True, error=error)
  if settings.runs_dir is not None:
    utils.check_writable(settings.runs_dir, prefix + "runs_dir", folder=True, error=error)


def evaluation_seed(settings):
  """The seed of the evaluation trials: `eval_seed`, else the training `seed`."""
  return settings.seed if settings.eval_seed is None else settings.eval_seed


def output_name(settings, extension):
  """compare.<extension>, or compare_seed<S>.<extension> for another evaluation seed."""
  held_out = evaluation_seed(settings) != settings.seed
  return (
    f"compare_seed{evaluation_seed(settings)}.{extension}" if held_out else f"compare.{extension}"
  )


def _training_overrides(settings):
  frames_per_batch = settings.train_worlds * settings.steps_per_batch
  return {
    "num_worlds": settings.train_worlds,
    "steps_per_batch": settings.steps_per_batch,
    "minibatch": min(settings.minibatch, frames_per_batch),
    "hidden": [int(h) for h in settings.hidden],
    "seed": settings.seed,
  }


def _check_inputs(settings):
  """Fails before any training if a strategy's inputs are missing."""
  needed = sorted(set().union(*settings.schedule))
  for name in needed:
    if not os.path.exists(template_checkpoint.shipped_path(name)):
      raise FileNotFoundError(
        f"no shipped template for {name!r} (the stability thresholds and the template-based "
        f"strategies need it); train one with python -m tmt_dmc.templates.train "
        f"--motion={name} --ship"
      )
  if "tmt" in settings.strategies:
    for vocabulary in settings.schedule:
      path = storage.default_path(vocabulary)
      if not os.path.exists(path):
        raise FileNotFoundError(
          f"TMT needs the tensor of {step_key(vocabulary)} at {path}; build it with "
          f"{storage.rebuild_command(vocabulary)}"
        )


def vocabulary_label(vocabulary):
  """`T+C+J` for trot, canter and jump."""
  return "+".join(ABBREVIATIONS.get(m, m) for m in vocabulary)


def runs_folder(settings):
  """Where the trained strategies' checkpoints are: `runs_dir`, else <out>/runs."""
  return settings.runs_dir or os.path.join(settings.out, "runs")


def run_folder(settings, strategy, vocabulary):
  return os.path.join(runs_folder(settings), strategy, step_key(vocabulary))


def step_budget_frames(settings, loaded, vocabulary):
  """A trained strategy's samples at one step: the templates of `vocabulary` together
  (`budget_of_templates`), else `budget_frames` (None: the hours bind)."""
  if settings.budget_of_templates:
    return int(common.templates_cost(loaded, vocabulary)["samples"])
  return settings.budget_frames


def _train(strategy, vocabulary, loaded, settings, stage=None):
  run_dir = run_folder(settings, strategy, vocabulary)
  overrides = _training_overrides(settings)
  common_args = {
    "budget_hours": settings.budget_hours,
    "budget_frames": step_budget_frames(settings, loaded, vocabulary),
    "progress": settings.progress,
    "label": f"{stage or strategy}, training",
    "snapshots": settings.snapshots,
  }
  if strategy == "imitation":
    payload = motion_imitation.train(vocabulary, run_dir, **common_args, **overrides)
    return motion_imitation.controller(payload, seed=settings.seed), payload, run_dir
  payload = gating.train(loaded, vocabulary, run_dir, **common_args, **overrides)
  return gating.controller(payload, loaded, seed=settings.seed), payload, run_dir


def run(settings):
  """Trains, evaluates and writes the comparison; returns the JSON-ready result."""
  settings = dataclasses.replace(
    settings,
    strategies=parse_strategies(settings.strategies),
    schedule=parse_schedule(
      [step_key(v) if not isinstance(v, str) else v for v in settings.schedule]
    ),
  )
  check_settings(settings)
  _check_inputs(settings)
  torch.set_num_threads(1)
  union = tuple(dict.fromkeys(m for vocabulary in settings.schedule for m in vocabulary))
  loaded = {name: templates.load(name) for name in union}
  threads = settings.threads or utils.available_cores()
  # One set of "stable" thresholds for every strategy: the templates' own steady state.
  steady = transitions.steady_state(
    loaded,
    union,
    num_worlds=settings.steady_worlds,
    seed=evaluation_seed(settings),
    num_threads=threads,
  )
  result = _header(settings, loaded, steady)
  # What each strategy has spent so far (the trained ones re-train at every step), and
  # TMT's population hours (None once a tensor's are unknown).
  tally = {
    "trained": {s: {"hours": 0.0, "samples": 0} for s in settings.strategies},
    "population_hours": 0.0,
  }
  stages = len(settings.schedule) * len(settings.strategies)
  for step, vocabulary in enumerate(settings.schedule):
    key = step_key(vocabulary)
    tmt_step = None
    if "tmt" in settings.strategies:
      tmt_step = tmt.controller(loaded, vocabulary, seed=settings.seed)
      spent = tmt_step[1]["population_hours"]
      known = spent is not None and tally["population_hours"] is not None
      tally["population_hours"] = tally["population_hours"] + spent if known else None
    for number, strategy in enumerate(settings.strategies):
      # The bars' label: `imitation T+C+J: 5 of 8` (the strategy and step, and how far).
      stage = (
        f"{strategy} {vocabulary_label(vocabulary)}: "
        f"{step * len(settings.strategies) + number + 1} of {stages}"
      )
      started = time.time()
      controller, breakdown, trained, run_dir = _strategy_step(
        strategy, vocabulary, loaded, settings, tally, tmt_step, stage
      )
      setup_s = time.time() - started
      started = time.time()
      budget = step_budget_frames(settings, loaded, vocabulary)
      cells = _evaluate_step(
        controller, vocabulary, settings, steady, threads, strategy, run_dir, stage, budget
      )
      result["results"][strategy][key] = {
        **_cost(strategy, breakdown, tally),
        "paper_hours": PAPER.get(strategy, {}).get(key, {}).get("hours"),
        "cost": breakdown,
        "trained": trained,
        "pairs": cells,
        "setup_s": setup_s,
        "evaluation_s": time.time() - started,
      }
      utils.write_json(os.path.join(settings.out, output_name(settings, "json")), result)
  result["forgetting"] = forgetting(result, settings)
  result["complete"] = True
  write_outputs(result, settings)
  return result


def _header(settings, loaded, steady):
  """The result before any strategy ran: settings, steady state, templates, the paper's."""
  return {
    "settings": {
      **{k: v for k, v in dataclasses.asdict(settings).items() if k != "schedule"},
      "schedule": [step_key(v) for v in settings.schedule],
      "commit": utils.code_version(),
      "date": time.strftime("%Y-%m-%d %H:%M:%S"),
      "machine": machine(),
    },
    "steady_state": steady,
    "templates": {
      m: {"content_hash": t.content_hash, **{k: t.metadata[k] for k in ("samples", "wall_hours")}}
      for m, t in loaded.items()
    },
    "paper": PAPER,
    "results": {s: {} for s in settings.strategies},
    "complete": False,
  }


def _strategy_step(strategy, vocabulary, loaded, settings, tally, tmt_step, stage=None):
  """(controller, cost breakdown, what was trained, run folder) of one strategy at one
  vocabulary step; a trained strategy's spending goes into `tally`. stage: the progress
  bars' label."""
  run_dir, trained = None, None
  breakdown = {"templates_hours": 0.0, "templates_samples": 0}
  if strategy in TRAINED:
    controller, payload, run_dir = _train(strategy, vocabulary, loaded, settings, stage)
    spent = payload["metadata"]
    so_far = tally["trained"][strategy]
    so_far["hours"] += spent["wall_hours"]
    so_far["samples"] += spent["samples"]
    trained = {"wall_hours": spent["wall_hours"], "samples": spent["samples"]}
    breakdown.update(
      training_hours_this_step=spent["wall_hours"],
      training_samples_this_step=spent["samples"],
      training_hours_cumulative=so_far["hours"],
      training_samples_cumulative=so_far["samples"],
      retrained="from scratch",
    )
  elif strategy == "value_function":
    controller, _ = value_function.controller(loaded, vocabulary, seed=settings.seed)
  else:
    controller, tmt_cost = tmt_step
    breakdown.update(
      population_hours_this_step=tmt_cost["population_hours"],
      population_hours_cumulative=tally["population_hours"],
      population_source=tmt_cost["breakdown"]["population_source"],
      tensor=tmt_cost["breakdown"]["tensor"],
    )
  if strategy != "imitation":
    template_cost = common.templates_cost(loaded, vocabulary)
    breakdown.update(
      templates_hours=template_cost["hours"], templates_samples=template_cost["samples"]
    )
  return controller, breakdown, trained, run_dir


def _cost(strategy, breakdown, tally):
  """Cumulative hours and samples of a strategy: templates, training, TMT's population."""
  so_far = tally["trained"][strategy]
  hours = breakdown["templates_hours"] + so_far["hours"]
  if strategy == "tmt":
    population = tally["population_hours"]
    hours = hours + population if population is not None else None
  return {"hours": hours, "samples": breakdown["templates_samples"] + so_far["samples"]}


def _evaluate_step(
  controller, vocabulary, settings, steady, threads, strategy, run_dir, stage=None, budget=None
):
  """The success of every ordered pair of `vocabulary`, with the cell's provenance
  (budget: the trained strategies' samples at this step, `step_budget_frames`)."""
  pairs = success.evaluate_pairs(
    controller,
    vocabulary,
    trials=settings.trials,
    seed=evaluation_seed(settings),
    num_worlds=settings.num_worlds,
    warmup_s=settings.warmup_s,
    settle_s=settings.settle_s,
    hold_s=settings.hold_s,
    num_threads=threads,
    progress=settings.progress,
    steady=steady,
    label=f"{stage or strategy}, evaluating",
  )
  paper = PAPER.get(strategy, {}).get(step_key(vocabulary), {})
  commit = utils.code_version()
  return {
    pair: {
      **row,
      "paper": paper.get("success", {}).get(pair),
      "seed": evaluation_seed(settings),
      "training_seed": settings.seed,
      "commit": commit,
      "budget_hours": settings.budget_hours if strategy in TRAINED else None,
      "budget_frames": budget if strategy in TRAINED else None,
      "trials_requested": settings.trials,
      "run": run_dir,
    }
    for pair, row in pairs.items()
  }


def forgetting(result, settings):
  """Success on the previous vocabulary's pairs before and after each new motion joined."""
  rows = []
  for before, after in itertools.pairwise(settings.schedule):
    added = [m for m in after if m not in before]
    for strategy in settings.strategies:
      cells = result["results"][strategy]
      for pair in pairs_of(before):
        old = cells[step_key(before)]["pairs"][pair]["success_rate"]
        new = cells[step_key(after)]["pairs"][pair]["success_rate"]
        rows.append(
          {
            "strategy": strategy,
            "pair": pair,
            "added": added,
            "before": old,
            "after": new,
            "change": None if old is None or new is None else new - old,
            "before_step": step_key(before),
            "after_step": step_key(after),
          }
        )
  return rows


def _rate(value):
  return "-" if value is None else f"{value:.2f}"


def _pair_label(pair):
  m, n = pair.split(":")
  return f"{ABBREVIATIONS.get(m, m)}→{ABBREVIATIONS.get(n, n)}"


def machine():
  """Where the run ran, in words: the figures are wall-clock hours on it."""
  return (
    f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores, {platform.python_version()}"
  )


def _seed_text(settings):
  if evaluation_seed(settings) == settings.seed:
    return f"seed {settings.seed}"
  return f"evaluation seed {evaluation_seed(settings)} (trained on seed {settings.seed})"


def _budget_text(settings):
  if settings.budget_of_templates:
    return f"the templates' samples of the step's vocabulary (at most {settings.budget_hours} h)"
  if settings.budget_frames is None:
    return f"{settings.budget_hours} h"
  return f"{settings.budget_frames:.2g} samples (at most {settings.budget_hours} h)"


def markdown(result, settings):
  columns = pairs_of(settings.schedule[-1])
  lines = [
    "# Table 1: transition success and training cost",
    "",
    f"Commit {result['settings']['commit']}, {result['settings'].get('date', '?')} on "
    f"{result['settings'].get('machine', '?')}; {_seed_text(settings)}, {settings.trials} trials per "
    f"ordered pair, training budget {_budget_text(settings)} per trained strategy per "
    "vocabulary step. Cells: ours (paper). Hours are cumulative wall-clock hours on this "
    "machine (paper: theirs), templates included where used.",
    "",
    "| strategy | motions | hours (paper) | samples | "
    + " | ".join(_pair_label(p) for p in columns)
    + " | invalid |",
    "| --- | --- | --- | --- | " + " | ".join("---" for _ in columns) + " | --- |",
  ]
  for strategy in settings.strategies:
    for vocabulary in settings.schedule:
      row = result["results"][strategy][step_key(vocabulary)]
      hours = "?" if row["hours"] is None else f"{row['hours']:.2f}"
      paper_hours = "" if row["paper_hours"] is None else f" ({row['paper_hours']:.2f})"
      cells = []
      for pair in columns:
        cell = row["pairs"].get(pair)
        if cell is None:
          cells.append("")
          continue
        paper = "" if cell["paper"] is None else f" ({_rate(cell['paper'])})"
        cells.append(_rate(cell["success_rate"]) + paper)
      motions_label = vocabulary_label(vocabulary)
      invalid = sum(c["invalid"] for c in row["pairs"].values())
      total = sum(c["invalid"] + c["trials"] for c in row["pairs"].values())
      lines.append(
        f"| {TITLES[strategy]} | {motions_label} | {hours}{paper_hours} | {row['samples']:.3g} | "
        + " | ".join(cells)
        + f" | {invalid / max(total, 1):.2f} |"
      )
  if result.get("forgetting"):
    lines += [
      "",
      "## Forgetting: the earlier pairs before and after a motion joins",
      "",
      "| strategy | pair | added | before | after | change |",
      "| --- | --- | --- | --- | --- | --- |",
    ]
    for row in result["forgetting"]:
      change = "-" if row["change"] is None else f"{row['change']:+.2f}"
      lines.append(
        f"| {TITLES[row['strategy']]} | {_pair_label(row['pair'])} | {'+'.join(row['added'])} | "
        f"{_rate(row['before'])} | {_rate(row['after'])} | {change} |"
      )
  lines += [
    "",
    "Invalid: the fraction of trials whose source fell during the warm-up, before the "
    "request (left out of the success rates; '-' where every trial of a pair was).",
    "",
    "Costs: Motion Imitation and the Gating Network are re-trained from scratch at every "
    "step (their one-hot inputs and the gate's outputs grow), and every step's training "
    "counts; the Gating Network, the Value Function and TMT add the templates' training "
    "(checkpoint metadata); TMT adds every step's tensor population (tensor metadata or "
    "the build log).",
    "",
  ]
  return "\n".join(lines)


def _bar_note(axis, x, value, color):
  """A bar too low to see told apart from a missing one: "0.00" (measured, none succeeded)
  or "n/a" (no cell: the strategy has no result for the pair)."""
  text = {"rotation": 90, "ha": "center", "va": "bottom", "fontsize": 7.5}
  if value is None or not np.isfinite(value):
    axis.text(x, 0.015, "n/a", color="#666666", **text)
    return "n/a"
  if value < 0.005:
    axis.plot(x, 0.0, marker="o", color=color, markersize=4, clip_on=False, zorder=4)
    axis.text(x, 0.03, "0.00", color=color, fontweight="bold", **text)
    return "0.00"
  return None


def plot(result, settings, path):
  """Draws the bars of every step; returns the notes on bars too low to see, (strategy,
  step, pair, "0.00" or "n/a")."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  from matplotlib.lines import Line2D

  steps = settings.schedule
  figure, axes = plt.subplots(1, len(steps), figsize=(5 + 2.5 * len(steps), 4.6), squeeze=False)
  width = 0.8 / len(settings.strategies)
  colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
  handles, notes = [], []
  for axis, vocabulary in zip(axes[0], steps, strict=True):
    columns = pairs_of(vocabulary)
    x = np.arange(len(columns))
    handles = []
    for s, strategy in enumerate(settings.strategies):
      row = result["results"][strategy].get(step_key(vocabulary), {}).get("pairs", {})
      ours = [row.get(p, {}).get("success_rate") for p in columns]
      paper = [row.get(p, {}).get("paper") for p in columns]
      offset = x - 0.4 + width * (s + 0.5)
      color = colors[s % len(colors)]
      values = [np.nan if v is None else v for v in ours]
      handles.append(axis.bar(offset, values, width, label=TITLES[strategy], color=color))
      for where, value, pair in zip(offset, values, columns, strict=True):
        note = _bar_note(axis, where, value, color)
        if note:
          notes.append((strategy, step_key(vocabulary), pair, note))
      marks = [np.nan if v is None else v for v in paper]
      axis.scatter(offset, marks, marker="_", color="black", s=120, zorder=3, clip_on=False)
    axis.set_xticks(x, [_pair_label(p) for p in columns])
    axis.set_ylim(0, 1.05)
    axis.set_title(vocabulary_label(vocabulary))
    axis.set_ylabel("success rate")
  paper = Line2D([], [], marker="_", color="black", linestyle="none", markersize=12)
  figure.legend(
    [*handles, paper],
    [*(TITLES[s] for s in settings.strategies), "the paper's (Table 1)"],
    loc="lower center",
    ncol=len(settings.strategies) + 1,
    fontsize=8,
    frameon=False,
  )
  figure.suptitle(
    f"Transition success (bars: ours; black ticks: the paper; 0.00: none succeeded, n/a: no "
    f"result), {_seed_text(settings)}",
    fontsize=10,
  )
  figure.tight_layout(rect=(0, 0.07, 1, 1))
  with utils.atomic_path(path) as temporary:
    figure.savefig(temporary, dpi=100)
  plt.close(figure)
  return notes


def replot(json_path, path=None):
  """Redraws `compare.png` (beside `json_path`, or at `path`) from a written `compare.json`,
  without training or evaluating anything; returns the figure's path and `plot`'s notes."""
  with open(json_path) as file:
    result = json.load(file)
  recorded = result["settings"]
  settings = Settings(
    strategies=parse_strategies(recorded["strategies"]),
    schedule=parse_schedule(recorded["schedule"]),
    seed=recorded["seed"],
  )
  path = path or os.path.join(os.path.dirname(json_path), "compare.png")
  return path, plot(result, settings, path)


def write_outputs(result, settings):
  os.makedirs(settings.out, exist_ok=True)
  utils.write_json(os.path.join(settings.out, output_name(settings, "json")), result)
  with utils.atomic_write(os.path.join(settings.out, output_name(settings, "md")), "w") as file:
    file.write(markdown(result, settings))
  plot(result, settings, os.path.join(settings.out, output_name(settings, "png")))


def settings_from_flags():
  values = {
    name: FLAGS[name].value
    for name in (
      "trials",
      "budget_hours",
      "num_worlds",
      "train_worlds",
      "steps_per_batch",
      "minibatch",
      "hidden",
      "steady_worlds",
    )
  }
  if FLAGS.quick:
    for name, value in QUICK.items():
      if not FLAGS[name].present:
        values[name] = value
  settings = Settings(
    strategies=parse_strategies(FLAGS.strategies),
    schedule=parse_schedule(FLAGS.vocab_schedule),
    seed=FLAGS.seed,
    eval_seed=FLAGS.eval_seed,
    budget_frames=FLAGS.budget_frames,
    budget_of_templates=FLAGS.budget_of_templates,
    out=FLAGS.out,
    runs_dir=FLAGS.runs_dir,
    threads=FLAGS.threads,
    progress=FLAGS.progress,
    trials=values["trials"],
    budget_hours=values["budget_hours"],
    num_worlds=values["num_worlds"],
    train_worlds=values["train_worlds"],
    steps_per_batch=values["steps_per_batch"],
    minibatch=values["minibatch"],
    hidden=tuple(int(h) for h in values["hidden"]),
    steady_worlds=values["steady_worlds"],
    settle_s=FLAGS.settle_s,
    hold_s=FLAGS.hold_s,
  )
  check_settings(settings, prefix="--")
  return settings


def main(argv):
  del argv
  if FLAGS.replot:
    path, notes = replot(FLAGS.replot)
    print(f"wrote {path}; bars noted: {notes}")
    return
  try:
    settings = settings_from_flags()
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  result = run(settings)
  print(markdown(result, settings))
  print(json.dumps({"out": settings.out, "complete": result["complete"]}))


if __name__ == "__main__":
  define_flags()
  app.run(main)
