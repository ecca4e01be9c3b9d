"""Queries on the quality tables: when to switch from one template to another, and to what.

Every query takes either a `TransitionTensor` (its `QualityTables` are computed with
`preferences`) or precomputed `QualityTables` (then `preferences`, if given, must match
the tables'), and motions by name.

- `best_transition`: the (φ, ω) cell of highest quality Q_w = ψ_w(δ) · Γ_w.
- `best_reachable`: the same over the source phases reached within a wait from now.
- `top_k`: the k best cells, best first.
- `selection=` picks the table maximized, for the paper's ablation: "quality" (Q),
  "outcome" (Γ alone), "stability" (ψ alone), "cautious" (Q̃, beyond the paper, for fine
  grids: `tensor.quality`), "verified" (Q with the best cells' Γ re-measured on fresh
  samples, beyond the paper: `tensor.resampling`), or "random" (switch at once, to a random
  destination phase; needs `rng`, a `numpy.random.Generator`).
- `plan_route`: beyond the paper, a route through intermediate motions when the direct
  transition is unreliable (Dijkstra; see its docstring for the edge cost).

Ties go to the first cell in (φ, ω) order, or, in `best_reachable`, to the shortest wait.
"""

import dataclasses
import heapq
import math

import numpy as np

from tmt_dmc.motions.motion import check_phase
from tmt_dmc.tensor.quality import SELECTIONS, QualityTables, _preferences, quality
from tmt_dmc.tensor.transition_tensor import TransitionTensor

ALL_SELECTIONS = SELECTIONS + ("random",)
# Phases this close below a grid phase count as on it (float error of φ_i − φ0).
PHASE_TOLERANCE = 1e-12


@dataclasses.dataclass(frozen=True)
class Transition:
  """One switch: from `source` at `source_phase` to `destination` started at `destination_phase`.

  Attributes:
    source, destination: motion names.
    source_cell, destination_cell: the (φ, ω) cell indices.
    source_phase, destination_phase: φ_i = i / P and ω_j = j / Q.
    quality, outcome, stability: Q_w, Γ_w and ψ_w(δ) of the cell.
    alive_fraction: η_w(δ), the fraction alive over the cell's neighbourhood.
    cell_alive_fraction: the fraction alive over the cell's own samples.
    duration, effort, accuracy: means over the cell's alive, stabilized samples (NaN if none).
    wait_s: seconds to wait in the source motion before switching (`best_reachable`).
    selection: the rule that chose it.
    verified, verified_outcome: whether fresh samples verified the cell, and their mean Γ_v
      (None if not verified; `tensor.resampling`).
  """

  source: str
  destination: str
  source_cell: int
  destination_cell: int
  source_phase: float
  destination_phase: float
  quality: float
  outcome: float
  stability: float
  alive_fraction: float
  cell_alive_fraction: float
  duration: float
  effort: float
  accuracy: float
  wait_s: float = 0.0
  selection: str = "quality"
  verified: bool = False
  verified_outcome: float | None = None


def tables_of(tables_or_tensor, preferences=None):
  """`QualityTables` of a tensor (computed) or tables (checked against `preferences`)."""
  if isinstance(tables_or_tensor, TransitionTensor):
    return quality(tables_or_tensor, preferences)
  if isinstance(tables_or_tensor, QualityTables):
    if preferences is not None and _preferences(preferences) != tables_or_tensor.preferences:
      raise ValueError(
        f"the tables were computed with {tables_or_tensor.preferences}, not {preferences}; "
        "pass the TransitionTensor to recompute them with other preferences"
      )
    return tables_or_tensor
  raise ValueError(
    f"expected a TransitionTensor or QualityTables; got {type(tables_or_tensor).__name__}"
  )


def _pair(tables, source, destination):
  m, n = tables.index(source), tables.index(destination)
  if m == n:
    raise ValueError(
      f"source and destination are the same motion {tables.vocabulary[m]!r}; "
      "a transition needs two different motions"
    )
  return m, n


def _selection(selection):
  if selection not in ALL_SELECTIONS:
    raise ValueError(f"selection must be one of {ALL_SELECTIONS}; got {selection!r}")
  return selection


def _rng(rng):
  if not isinstance(rng, np.random.Generator):
    raise ValueError(
      'selection="random" needs rng, a numpy.random.Generator (np.random.default_rng(seed)); '
      f"got {rng!r}"
    )
  return rng


def _transition(tables, m, n, i, j, selection, wait_s=0.0):
  w = (m, i, n, j)
  return Transition(
    source=tables.vocabulary[m],
    destination=tables.vocabulary[n],
    source_cell=int(i),
    destination_cell=int(j),
    source_phase=float(i / tables.source_cells),
    destination_phase=float(j / tables.destination_cells),
    quality=float(tables.quality[w]),
    outcome=float(tables.consolidated[w]),
    stability=float(tables.stability[w]),
    alive_fraction=float(tables.alive_fraction[w]),
    cell_alive_fraction=float(tables.cell_alive_fraction[w]),
    duration=float(tables.duration[w]),
    effort=float(tables.effort[w]),
    accuracy=float(tables.accuracy[w]),
    wait_s=float(wait_s),
    selection=selection,
    verified=bool(tables.verified[w]),
    verified_outcome=float(tables.verified_consolidated[w]) if tables.verified[w] else None,
  )


def best_transition(
  tables_or_tensor, source, destination, preferences=None, selection="quality", rng=None
):
  """The best cell (φ, ω) to switch from `source` to `destination`.

  Args:
    tables_or_tensor: `QualityTables` or a `TransitionTensor`.
    source, destination: motion names of the vocabulary, different.
    preferences: `Preferences` for a tensor (or to check the tables').
    selection: "quality" (argmax Q, the paper's), "outcome" (argmax Γ), "stability"
      (argmax ψ), "cautious" (argmax Q̃ = ψ·min(Γ, Γ̄), beyond the paper: see
      `tensor.quality`) or "random" (a random source and destination cell, from `rng`).
    rng: a `numpy.random.Generator`, for "random" only.

  Returns:
    A `Transition`.
  """
  tables = tables_of(tables_or_tensor, preferences)
  m, n = _pair(tables, source, destination)
  selection = _selection(selection)
  if selection == "random":
    rng = _rng(rng)
    i = rng.integers(tables.source_cells)
    j = rng.integers(tables.destination_cells)
  else:
    scores = tables.table(selection)[m, :, n, :]
    i, j = np.unravel_index(np.argmax(scores), scores.shape)
  return _transition(tables, m, n, i, j, selection)


def _period(source, period_s):
  if period_s is None:
    from tmt_dmc import motions

    if source not in motions.names():
      raise ValueError(
        f"no registered motion {source!r} to take the period of (registered: "
        f"{list(motions.names())}); pass period_s, its cycle's duration in seconds"
      )
    return motions.get(source).period
  period = float(period_s)
  if not (math.isfinite(period) and period > 0.0):
    raise ValueError(f"period_s must be a positive number of seconds; got {period_s!r}")
  return period


def source_waits(source_cells, current_phase, period_s):
  """Seconds from `current_phase` until each source phase φ_i = i / P comes round (cyclic)."""
  phase = float(check_phase(current_phase))
  advance = np.mod(np.arange(source_cells) / source_cells - phase, 1.0)
  # A grid phase a rounding error behind us is where we are, not a whole cycle ahead.
  advance[advance > 1.0 - PHASE_TOLERANCE] = 0.0
  return advance * period_s


def best_reachable(
  tables_or_tensor,
  source,
  destination,
  current_phase,
  max_wait_s,
  preferences=None,
  selection="quality",
  rng=None,
  period_s=None,
):
  """The best cell over the source phases reached within `max_wait_s` seconds from now.

  The source motion's phase advances by dt / period (cyclic), so source cell i comes
  round after ((φ_i − current_phase) mod 1) · period seconds; cells reached within
  `max_wait_s` are candidates (ties go to the shortest wait). `max_wait_s` >= period / P
  always reaches one; `max_wait_s` >= period reaches all.

  Args:
    tables_or_tensor, source, destination, preferences: as for `best_transition`.
    current_phase: the source motion's phase now, in [0, 1).
    max_wait_s: the longest wait allowed, seconds, >= 0.
    selection: as for `best_transition`; "random" switches at once (wait 0) from the
      cell nearest `current_phase` to a random destination phase.
    rng: a `numpy.random.Generator`, for "random" only.
    period_s: the source cycle's duration; default the built-in motion's
      (`tmt_dmc.motions.get(source).period`).

  Returns:
    A `Transition` with `wait_s` set.

  Raises:
    ValueError: for a negative or non-numeric wait, a phase outside [0, 1), or no grid
      phase within the wait (the message says how long the next one takes).
  """
  tables = tables_of(tables_or_tensor, preferences)
  m, n = _pair(tables, source, destination)
  selection = _selection(selection)
  try:
    max_wait = float(max_wait_s)
  except (TypeError, ValueError) as error:
    raise ValueError(f"max_wait_s must be a number of seconds >= 0; got {max_wait_s!r}") from error
  if math.isnan(max_wait) or max_wait < 0.0:
    raise ValueError(f"max_wait_s must be >= 0 seconds; got {max_wait_s!r}")
  phase = float(check_phase(current_phase))
  if selection == "random":
    rng = _rng(rng)
    i = int(np.rint(phase * tables.source_cells)) % tables.source_cells
    j = rng.integers(tables.destination_cells)
    return _transition(tables, m, n, i, j, selection, wait_s=0.0)
  waits = source_waits(tables.source_cells, phase, _period(tables.vocabulary[m], period_s))
  order = np.argsort(waits, kind="stable")
  order = order[waits[order] <= max_wait + PHASE_TOLERANCE]
  if len(order) == 0:
    raise ValueError(
      f"no source phase of {tables.vocabulary[m]!r} on the {tables.source_cells}-cell grid is "
      f"reached within max_wait_s={max_wait_s} from phase {phase}; the next comes in "
      f"{waits.min():.4g} s"
    )
  scores = tables.table(selection)[m, :, n, :][order]
  row, j = np.unravel_index(np.argmax(scores), scores.shape)
  i = order[row]
  return _transition(tables, m, n, i, j, selection, wait_s=waits[i])


def top_k(tables_or_tensor, source, destination, k, preferences=None, selection="quality"):
  """The `k` best cells (φ, ω) from `source` to `destination`, best first (ties: cell order).

  `selection` is "quality", "outcome", "stability" or "cautious" (see `best_transition`).
  """
  tables = tables_of(tables_or_tensor, preferences)
  m, n = _pair(tables, source, destination)
  if selection not in SELECTIONS:
    raise ValueError(f"top_k ranks by one of {SELECTIONS}; got selection={selection!r}")
  cells = tables.source_cells * tables.destination_cells
  if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= cells:
    raise ValueError(f"k must be an integer in [1, {cells}] (the P x Q cells); got {k!r}")
  scores = tables.table(selection)[m, :, n, :].ravel()
  best = np.argsort(-scores, kind="stable")[:k]
  return [
    _transition(
      tables,
      m,
      n,
      *np.unravel_index(flat, (tables.source_cells, tables.destination_cells)),
      selection,
    )
    for flat in best
  ]


def edge_cost(transition, best_quality, tie_break=1e-3, alive=None):
  """The cost of one hop of `plan_route`: −log η_w(δ) + tie_break · (2 − Q_w / Q_best).

  −log of the alive fraction at the edge's best cell, so a route's cost is −log of the
  product of its hops' alive fractions (its survival odds, hops taken as independent);
  plus a small tie-break: `tie_break` per hop (fewer hops at equal reliability) and up to
  `tie_break` more as the edge's quality falls below `best_quality`, the best edge's.
  Non-negative, as Dijkstra needs; infinite for an edge nobody survives. alive: a
  survival rate to use instead of the tensor's (e.g. one measured by `tensor.evaluate`).
  """
  alive = transition.alive_fraction if alive is None else float(alive)
  if alive <= 0.0:
    return math.inf
  shortfall = 1.0 - transition.quality / best_quality if best_quality > 0.0 else 1.0
  return -math.log(alive) + tie_break * (1.0 + shortfall)


# An intermediate motion is played for a whole cycle, then the next hop waits for its source
# phase: on average half a cycle more.
INTERMEDIATE_CYCLES = 1.5
# The first hop waits for its source phase: on average half a cycle of the source.
FIRST_WAIT_CYCLES = 0.5
# The destination has settled once it has played one stability window: a cycle, at most
# this long (`transitions.STABLE_WINDOW_MAX_S`, which a test keeps equal).
SETTLE_WINDOW_MAX_S = 1.0


def _fixed_seconds(source, destination, periods):
  """What every route from source to destination spends outside its hops and intermediates."""
  return FIRST_WAIT_CYCLES * float(periods[source]) + min(
    float(periods[destination]), SETTLE_WINDOW_MAX_S
  )


def route_seconds(route, periods):
  """The expected time from a request until its destination has settled along `route`.

  The first hop's wait for its source phase (half a source cycle), the hops' waits and
  durations, `INTERMEDIATE_CYCLES` of each motion in between, and one stability window of
  the destination (`periods`: motion name -> period, s).
  """
  names = {route[0].source} | {t.destination for t in route}
  missing = sorted(names - set(periods))
  if missing:
    raise ValueError(f"periods: no period for {missing}; expected one per motion")
  hops = sum(t.wait_s + t.duration for t in route)
  between = sum(INTERMEDIATE_CYCLES * float(periods[t.destination]) for t in route[:-1])
  return _fixed_seconds(route[0].source, route[-1].destination, periods) + hops + between


def plan_route(
  tables_or_tensor,
  source,
  destination,
  preferences=None,
  min_quality=None,
  tie_break=1e-3,
  periods=None,
  max_seconds=None,
  reliability=None,
):
  """The most reliable chain of transitions from `source` to `destination` (Dijkstra).

  Beyond the paper: on the graph of motions, each ordered pair is an edge through its best
  cell (`best_transition`), costing `edge_cost` (−log alive fraction plus a small
  tie-break on quality), so a route m → k → n wins when its hops' alive fractions
  multiply to more than the direct edge's. Between hops the character plays the
  intermediate motion until the next hop's source phase comes round (`best_reachable`).

  Args:
    tables_or_tensor, source, destination, preferences: as for `best_transition`.
    min_quality: if given, edges of lower quality are left out.
    tie_break: the tie-break's scale (>= 0; keep it well below −log of the alive fractions
      you care to tell apart).
    periods, max_seconds: if max_seconds is given, only routes whose destination is
      expected to have settled within that long (`route_seconds`, with the motions'
      `periods`) are considered; the direct transition always is. A route through stand or
      sit (2 s cycles) takes over 3 s.
    reliability: {(source name, destination name): success rate in [0, 1]} to rate those
      edges by instead of the tensor's neighbourhood alive fraction: the rates a
      `tensor.evaluate` run measured (`success.load_reliability`), say. Measure them
      on other trials (another seed) than the ones you judge the routes by.

  Returns:
    The route's `Transition`s, in order (one for a direct route).

  Raises:
    ValueError: for unknown or equal motions, or when no route has survivors on every hop.
  """
  tables = tables_of(tables_or_tensor, preferences)
  start, goal = _pair(tables, source, destination)
  tie_break = float(tie_break)
  if not (math.isfinite(tie_break) and tie_break >= 0.0):
    raise ValueError(f"tie_break must be finite and >= 0; got {tie_break}")
  count = len(tables.vocabulary)
  edges = {
    (a, b): best_transition(tables, a, b) for a in range(count) for b in range(count) if a != b
  }
  if min_quality is not None:
    edges = {key: edge for key, edge in edges.items() if edge.quality >= float(min_quality)}
  best_quality = max((edge.quality for edge in edges.values()), default=0.0)
  measured = _reliability_by_index(tables.vocabulary, reliability)
  costs = {
    key: edge_cost(edge, best_quality, tie_break, alive=measured.get(key))
    for key, edge in edges.items()
  }
  if max_seconds is not None:
    return _timed_route(tables, edges, costs, start, goal, periods, float(max_seconds))
  route = _shortest_path(costs, count, start, goal)
  if route is None:
    limit = "" if min_quality is None else f" with quality >= {min_quality}"
    raise ValueError(
      f"no route from {tables.vocabulary[start]!r} to {tables.vocabulary[goal]!r} whose every "
      f"transition{limit} has survivors"
    )
  return [edges[(a, b)] for a, b in zip(route[:-1], route[1:], strict=True)]


def _shortest_path(costs, count, start, goal):
  """Dijkstra over `costs` {(a, b): cost}: the node list from start to goal, or None."""
  distance = {start: 0.0}
  previous = {}
  frontier = [(0.0, start)]
  done = set()
  while frontier:
    cost, node = heapq.heappop(frontier)
    if node in done:
      continue
    done.add(node)
    if node == goal:
      break
    for after in range(count):
      step = costs.get((node, after), math.inf)
      if after in done or math.isinf(step):
        continue
      if cost + step < distance.get(after, math.inf):
        distance[after] = cost + step
        previous[after] = node
        heapq.heappush(frontier, (cost + step, after))
  if goal not in done:
    return None
  route = [goal]
  while route[-1] != start:
    route.append(previous[route[-1]])
  return route[::-1]


def _reliability_by_index(vocabulary, reliability):
  if reliability is None:
    return {}
  out = {}
  for pair, rate in dict(reliability).items():
    if not (isinstance(pair, tuple) and len(pair) == 2 and set(pair) <= set(vocabulary)):
      raise ValueError(
        f"reliability: keys are (source, destination) motion names of {list(vocabulary)}; "
        f"got {pair!r}"
      )
    rate = float(rate)
    if not 0.0 <= rate <= 1.0:
      raise ValueError(f"reliability: a success rate in [0, 1] for {pair}; got {rate}")
    out[(vocabulary.index(pair[0]), vocabulary.index(pair[1]))] = rate
  return out


def _timed_route(tables, edges, costs, start, goal, periods, max_seconds):
  """`plan_route` under a time budget: every simple path, searched depth first (a
  vocabulary has a handful of motions), pruned once over the budget."""
  if periods is None:
    raise ValueError("max_seconds needs periods: motion name -> cycle period in seconds")
  if not (math.isfinite(max_seconds) and max_seconds > 0.0):
    raise ValueError(f"max_seconds must be finite and > 0; got {max_seconds}")
  names = tables.vocabulary
  direct = edges.get((start, goal))
  best = (costs.get((start, goal), math.inf), 1, [direct] if direct is not None else None)

  def visit(node, path, cost, seconds):
    nonlocal best
    for after in range(len(names)):
      step = costs.get((node, after), math.inf)
      if after in path or math.isinf(step):
        continue
      hop = edges[(node, after)]
      total = seconds + hop.wait_s + hop.duration
      if node != start:  # `node` is played in between
        total += INTERMEDIATE_CYCLES * float(periods[names[node]])
      if total > max_seconds:
        continue
      if after == goal:
        if node != start and (cost + step, len(path)) < best[:2]:
          hops = [edges[(a, b)] for a, b in zip(path[:-1], path[1:], strict=True)]
          best = (cost + step, len(path), [*hops, hop])
      elif cost + step < best[0]:
        visit(after, path + [after], cost + step, total)

  missing = sorted(set(names) - set(periods))
  if missing:
    raise ValueError(f"periods: no period for {missing}; expected one per motion")
  visit(start, [start], 0.0, _fixed_seconds(names[start], names[goal], periods))
  if best[2] is None or math.isinf(best[0]):
    raise ValueError(
      f"no route from {names[start]!r} to {names[goal]!r} whose every transition has "
      f"survivors within {max_seconds} s"
    )
  return best[2]
