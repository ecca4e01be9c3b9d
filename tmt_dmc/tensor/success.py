"""Transition success rates: request each ordered transition from fresh source states.

The shared protocol of the tensor's evaluation and of the benchmark's comparison: for
each ordered pair (m, n), `trials` worlds start in m's reference at a random phase under
a random directive, run m's template for `warmup_s` (at least two cycles), and then
n is requested. A trial succeeds when the character is alive and stable in n (see
`transitions.first_stable_step`, with each destination's own steady-state thresholds from
`transitions.steady_state`) within `settle_s` (3 s) of the request and still alive
`hold_s` (5 s) after that. Trials whose source template fell before the request are
invalid: counted apart, not as failures.
"""

import dataclasses
import itertools
import json

import numpy as np

from tmt_dmc import motions, utils
from tmt_dmc.progress import bar as progress_bar
from tmt_dmc.sim.env import directive_range
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import transitions
from tmt_dmc.tensor.quality import quality


def parse_pairs(texts, vocabulary):
  """[(m, n)] from "m:n" strings (`tensor.evaluate --pairs`), or None for every ordered
  pair; bad input is a ValueError naming what is expected."""
  if not texts:
    return None
  pairs = []
  for text in texts:
    names = text.split(":")
    if len(names) != 2 or names[0] == names[1] or not set(names) <= set(vocabulary):
      raise ValueError(
        f"--pairs takes source:destination of two different motions of --vocab "
        f"({', '.join(vocabulary)}); got {text!r}"
      )
    pairs.append(tuple(names))
  return pairs


PREFERENCES_HELP = (
  "Weights duration,effort,accuracy of the consolidated outcome (default 1,1,1, the paper's; "
  "0,0,0: survival alone)."
)


def parse_preferences(texts):
  """`Preferences` from "duration,effort,accuracy" weights (`--preferences=1,1,1`, the
  paper's; 0,0,0 ranks by survival alone); bad input is a ValueError naming what is expected."""
  from tmt_dmc.tensor.quality import Preferences

  if texts is None:
    return Preferences()
  try:
    weights = [float(text) for text in texts]
  except ValueError:
    weights = []
  if len(weights) != 3:
    raise ValueError(
      "--preferences takes three weights >= 0, duration,effort,accuracy (1,1,1 is the "
      f"paper's Γ); got {','.join(texts)!r}"
    )
  return Preferences(*weights)


def load_reliability(path, vocabulary):
  """{(m, n): success rate} from a `tensor.evaluate` JSON, for `plan_route(reliability=)`.

  Raises ValueError (naming the file) for a file that is not such a JSON, or one whose
  pairs are not of `vocabulary`.
  """
  try:
    with open(path) as handle:
      success = json.load(handle)["success"]
    pairs = {tuple(key.split(":")): float(rate) for key, rate in success.items()}
  except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
    raise ValueError(
      f"{path}: expected the JSON of python -m tmt_dmc.tensor.evaluate (a 'success' map of "
      f"'source:destination' to rates); {error}"
    ) from error
  foreign = sorted(":".join(p) for p in pairs if len(p) != 2 or not set(p) <= set(vocabulary))
  if foreign:
    raise ValueError(f"{path}: pairs {foreign} are not of the vocabulary {list(vocabulary)}")
  return pairs


def evaluate_pairs(
  controller,
  vocabulary,
  trials=200,
  seed=0,
  num_worlds=256,
  warmup_s=1.0,
  settle_s=3.0,
  hold_s=5.0,
  pairs=None,
  num_threads=None,
  progress=True,
  steady=None,
  steady_speed_bins=transitions.STEADY_SPEED_BINS,
  label="transitions",
):
  """Success rate of every ordered pair, as {"m:n": {...}} plus totals.

  steady: the destinations' "stable" thresholds (`transitions.steady_state`, measured
  here with `steady_speed_bins` when not given). label: the progress bar's stage."""
  vocabulary = tuple(vocabulary)
  pairs = list(pairs or itertools.permutations(vocabulary, 2))
  jobs = np.array(
    [(vocabulary.index(m), vocabulary.index(n)) for m, n in pairs for _ in range(trials)]
  )
  # "Stable" per destination, as the tensor defines it (`transitions.steady_state`).
  steady = steady or transitions.steady_state(
    controller.templates,
    vocabulary,
    seed=seed,
    num_threads=num_threads,
    speed_bins=steady_speed_bins,
  )
  worlds = SwitchingWorlds(vocabulary, num_worlds, num_threads=num_threads, seed=seed)
  timing = _Timing(warmup_s, settle_s, hold_s)
  outcomes = _TrialOutcomes.empty(len(jobs))
  try:
    batches = range(0, len(jobs), num_worlds)
    counts = f"batches of {num_worlds} trials ({len(pairs)} pairs x {trials})"
    bar = progress_bar(batches, label, counts, disable=not progress)
    for batch, start in enumerate(bar):
      chunk = jobs[start : start + num_worlds]
      padded = np.resize(chunk, (num_worlds, 2))
      worlds.rng = np.random.default_rng([seed, batch])
      controller.rng = np.random.default_rng([seed, batch, 1])
      # A request, or a route, left from the last batch must not carry over to fresh worlds.
      getattr(controller, "clear_requests", controller.pending.clear)()
      source, destination = padded[:, 0], padded[:, 1]
      batch_outcomes = _run_trials(
        worlds, controller, vocabulary, source, destination, steady, timing
      )
      outcomes.store(slice(start, start + len(chunk)), batch_outcomes)
  finally:
    worlds.close()
  return {
    f"{m}:{n}": _pair_result(outcomes, slice(p * trials, (p + 1) * trials), motions.get(n))
    for p, (m, n) in enumerate(pairs)
  }


@dataclasses.dataclass(frozen=True)
class _Timing:
  """A trial's schedule, s: the source's warm-up (at least two of its cycles), then the
  time allowed to settle in the destination, then the time it must stay alive."""

  warmup_s: float
  settle_s: float
  hold_s: float


@dataclasses.dataclass
class _TrialOutcomes:
  """Per trial (all (trials,) arrays): what `_pair_result` tallies."""

  success: np.ndarray
  invalid: np.ndarray  # the source fell before the request: not counted
  settle_time: np.ndarray  # s from the request to the first stable cycle (NaN if none)
  fell: np.ndarray
  destination_speed: np.ndarray  # the destination's speed directive

  @classmethod
  def empty(cls, count):
    return cls(
      success=np.zeros(count, dtype=bool),
      invalid=np.zeros(count, dtype=bool),
      settle_time=np.full(count, np.nan),
      fell=np.zeros(count, dtype=bool),
      destination_speed=np.zeros(count),
    )

  def store(self, rows, batch):
    """Writes a batch's outcomes (of its first worlds; the rest are padding) into rows."""
    count = rows.stop - rows.start
    for field in dataclasses.fields(self):
      getattr(self, field.name)[rows] = getattr(batch, field.name)[:count]


def _run_trials(worlds, controller, vocabulary, source, destination, steady, timing):
  """One batch of trials, a world each: warm up in `source` (ids of `vocabulary`, (K,)),
  request `destination`, and watch it settle and hold. Returns the worlds' `_TrialOutcomes`."""
  dt = worlds.control_timestep
  num_worlds = len(source)
  all_worlds = np.arange(num_worlds)
  worlds.reset_to_reference(all_worlds, source, worlds.rng.random(num_worlds), noise=0.02)
  warmup = int(np.ceil(max(timing.warmup_s, 2.0 * worlds.periods[source].max()) / dt))
  bad = np.zeros(num_worlds, dtype=bool)
  for _ in range(warmup):
    # Falls alone count here, and below the pose error and contacts: no imitation reward.
    result = worlds.step(controller.act(worlds), measure="none")
    bad |= result["fell"] | result["diverged"]
  for k, name in enumerate(vocabulary):
    chosen = all_worlds[destination == k]
    if len(chosen):
      controller.request(worlds, chosen, name)
  steps = int(round((timing.settle_s + timing.hold_s) / dt))
  watched = _watch(worlds, controller, destination, steps)
  # The destination's speed directive: taken at the switch, or still pending.
  speed = worlds.directive[:, 0].copy()
  for world, pending in controller.pending.items():
    # A `Pending` (the unified controller), or a (destination, directive) pair (the
    # motion-imitation baseline's, which waits for the seam of its clip).
    directive = pending.directive if hasattr(pending, "directive") else pending[1]
    speed[world] = directive[0]
  pose_threshold, agreement_threshold = _step_thresholds(
    steady, worlds.names, destination, speed, watched["speed_by_step"]
  )
  first = transitions.first_stable_step(
    watched["pose_error"],
    watched["contacts"],
    watched["reference"],
    transitions.stable_window_steps(worlds.periods[destination], dt),
    pose_threshold,
    agreement_threshold,
  )
  alive = watched["alive"]
  settled = (first >= 0) & (first * dt <= timing.settle_s)
  return _TrialOutcomes(
    success=settled & alive & ~bad,
    invalid=bad,
    settle_time=np.where(first >= 0, first * dt, np.nan),
    fell=~alive,
    destination_speed=speed,
  )


def _watch(worlds, controller, destination, steps):
  """Steps the worlds `steps` times after the request, recording what "stable" is judged
  on: alive, and per step the pose error once in the destination (inf before), the feet's
  contacts and the reference's, and the speed directive once there (NaN before)."""
  num_worlds = worlds.num_worlds
  alive = np.ones(num_worlds, dtype=bool)
  pose_error = np.full((steps, num_worlds), np.inf)
  contacts = np.zeros((steps, num_worlds, 4), dtype=bool)
  reference = np.zeros((steps, num_worlds, 4), dtype=bool)
  speed_by_step = np.full((steps, num_worlds), np.nan)
  for step in range(steps):
    result = worlds.step(controller.act(worlds), measure="transition")
    alive &= ~(result["fell"] | result["diverged"])
    arrived = (worlds.active == destination) & alive
    pose_error[step, arrived] = result["pose_error"][arrived]
    speed_by_step[step, arrived] = worlds.directive[arrived, 0]
    contacts[step] = result["contacts"]
    for _, motion, group in worlds.groups():
      reference[step, group] = motion.foot_contacts(worlds.phase[group], worlds.directive[group, 0])
  return {
    "alive": alive,
    "pose_error": pose_error,
    "contacts": contacts,
    "reference": reference,
    "speed_by_step": speed_by_step,
  }


def _step_thresholds(steady, names, destination, speed, speed_by_step):
  """The destinations' (pose error, contact agreement) thresholds at their final speeds
  `speed` (K,), or per step (T, K) where the speed asked changed after the switch."""
  pose_threshold, agreement_threshold = transitions.thresholds_of(
    steady, names, destination, speed=speed
  )
  # A controller that raises the speed after the switch (`speed_ramp`): each step is
  # held to the thresholds of the speed asked at that step, not of the final one.
  changed = np.isfinite(speed_by_step) & (speed_by_step != speed[None, :])
  if changed.any():
    steps = len(speed_by_step)
    pose_threshold = np.repeat(pose_threshold[None, :], steps, axis=0)
    agreement_threshold = np.repeat(agreement_threshold[None, :], steps, axis=0)
    pose_threshold[changed], agreement_threshold[changed] = transitions.thresholds_of(
      steady,
      names,
      np.broadcast_to(destination, changed.shape)[changed],
      speed=speed_by_step[changed],
    )
  return pose_threshold, agreement_threshold


def _pair_result(outcomes, rows, destination):
  """One pair's row of `evaluate_pairs` from its trials' outcomes (`rows` of them)."""
  success, fell = outcomes.success[rows], outcomes.fell[rows]
  settle_time = outcomes.settle_time[rows]
  valid = ~outcomes.invalid[rows]
  failed = valid & ~success
  late = failed & ~fell & np.isfinite(settle_time)
  return {
    "success_rate": float(success[valid].mean()) if valid.any() else None,
    "trials": int(valid.sum()),
    "invalid": int((~valid).sum()),
    "mean_settle_s": float(np.nanmean(settle_time[valid & success]))
    if (valid & success).any()
    else None,
    # Why the failed trials failed: a fall, a stable cycle only after `settle_s`, or
    # none while alive (a destination that runs, but looser than in its own cycle).
    "failures": {
      "fell": int((failed & fell).sum()),
      "late": int(late.sum()),
      "never_stable": int((failed & ~fell & ~late).sum()),
    },
    "success_by_speed": success_by_speed(
      success[valid], outcomes.destination_speed[rows][valid], destination
    ),
  }


def success_by_speed(success, speed, destination, bins=4):
  """Success over equal bins of the destination's speed range, as rows of (speed range,
  trials, success rate): where in its range a destination is hard to enter (None for a
  motion that holds still)."""
  low, high = directive_range(destination)
  if high[0] <= low[0]:
    return None
  edges = np.linspace(low[0], high[0], bins + 1)
  rows = []
  for pair, inside in utils.bins_of(speed, edges):
    rows.append(
      {
        "speed": list(pair),
        "trials": int(inside.sum()),
        "success_rate": float(success[inside].mean()) if inside.any() else None,
      }
    )
  return rows


def held_out_alive(truth):
  """(M, P, M, Q) fraction alive over each cell's valid samples (NaN where none)."""
  valid = truth.valid
  count = valid.sum(-1)
  alive = (valid & truth.alive).sum(-1)
  return np.where(count > 0, alive / np.maximum(count, 1), np.nan)


def compare_selections(tensor, truth, selections, delta=None, verification=None):
  """Each selection's argmax cell per pair in `tensor`, scored by its alive fraction in
  `truth` (a tensor of the same grid, another seed: `experiments.selection_truth`).
  `verification` (fresh samples of `tensor`'s best cells, with a seed other than the
  truth's) is for the "verified" selection.

  Returns ({selection: {"pairs": {"m:n": {...}}, "min", "mean"}}, truth's (M, P, M, Q)
  alive fractions); a `truth` of another vocabulary or grid is a ValueError.
  """
  if (tensor.vocabulary, tensor.source_cells, tensor.destination_cells) != (
    truth.vocabulary,
    truth.source_cells,
    truth.destination_cells,
  ):
    raise ValueError(
      f"--truth must have --tensor's vocabulary and grid: {truth.vocabulary} "
      f"{truth.source_cells}x{truth.destination_cells} against {tensor.vocabulary} "
      f"{tensor.source_cells}x{tensor.destination_cells}"
    )
  tables = quality(tensor, delta=delta, verification=verification)
  truth_alive = held_out_alive(truth)
  results = {}
  for selection in selections:
    table = tables.table(selection)
    pairs = {}
    for m, n in itertools.permutations(range(len(tensor.vocabulary)), 2):
      scores = np.nan_to_num(table[m, :, n, :], nan=-np.inf)
      i, j = np.unravel_index(np.argmax(scores), scores.shape)
      pairs[f"{tensor.vocabulary[m]}:{tensor.vocabulary[n]}"] = {
        "cell": [int(i), int(j)],
        "in_sample_alive": float(tables.cell_alive_fraction[m, i, n, j]),
        "neighbourhood_alive": float(tables.alive_fraction[m, i, n, j]),
        "held_out_alive": float(truth_alive[m, i, n, j]),
      }
    held = [p["held_out_alive"] for p in pairs.values()]
    results[selection] = {"pairs": pairs, "min": float(min(held)), "mean": float(np.mean(held))}
  return results, truth_alive
