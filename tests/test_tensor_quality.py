"""Tests for the transition tensor's data, quality, queries and storage (synthetic, fast).

No simulation: tensors are filled by hand, and the vectorized quality is checked against
the loop reference, the queries against planted cells, and the file format against
round trips, failing saves and damaged files.
"""

import json
import math
import os

import numpy as np
import pytest

from tmt_dmc.tensor import (
  Preferences,
  TransitionTensor,
  best_reachable,
  best_transition,
  consolidated_samples,
  edge_cost,
  plan_route,
  quality,
  quality_reference,
  route_seconds,
  storage,
  top_k,
)

VOCAB = ("trot", "canter", "jump")
TABLES = (
  "samples",
  "consolidated",
  "cell_alive_fraction",
  "duration",
  "effort",
  "accuracy",
  "alive_fraction",
  "variance",
  "stability",
  "quality",
  "neighbourhood_consolidated",
  "cautious_quality",
)


def grid(tensor):
  """Broadcastable (i, j, r) indices covering one pair's whole (P, Q, R) block."""
  P, Q, R = tensor.source_cells, tensor.destination_cells, tensor.repetitions
  return np.arange(P)[:, None, None], np.arange(Q)[None, :, None], np.arange(R)[None, None, :]


def fill(tensor, m, n, alive=True, duration=0.5, effort=1.0, accuracy=1.0, diverged=False):
  tensor.set_samples(
    m,
    n,
    *grid(tensor),
    alive=alive,
    duration=duration,
    effort=effort,
    accuracy=accuracy,
    diverged=diverged,
  )


def fill_all(tensor, **outcomes):
  for m, n in tensor.pairs():
    fill(tensor, m, n, **outcomes)
  return tensor


def random_tensor(seed=0, cells=6, repetitions=3):
  """M = 3, P = Q = `cells`: dead, never-stabilized, diverged and unfilled samples mixed in."""
  rng = np.random.default_rng(seed)
  tensor = TransitionTensor.empty(VOCAB, cells, cells, repetitions)
  shape = (cells, cells, repetitions)
  for m, n in tensor.pairs():
    alive = rng.random(shape) > 0.3
    duration = np.where(alive, rng.uniform(0.1, 2.0, shape), np.nan)
    duration[rng.random(shape) < 0.1] = np.nan
    i, j, r = (np.broadcast_to(axis, shape) for axis in grid(tensor))
    keep = rng.random(shape) > 0.1
    tensor.set_samples(
      m,
      n,
      i[keep],
      j[keep],
      r[keep],
      alive=alive[keep],
      diverged=(rng.random(shape) < 0.1)[keep],
      duration=duration[keep],
      effort=rng.uniform(0.5, 3.0, shape)[keep],
      accuracy=rng.uniform(0.0, 20.0, shape)[keep],
    )
  return tensor


def assert_tables_equal(first, second, tolerance=1e-9):
  assert first.radius == second.radius
  for name in TABLES:
    a, b = getattr(first, name), getattr(second, name)
    assert np.array_equal(np.isnan(a), np.isnan(b)), name
    np.testing.assert_allclose(a, b, rtol=0, atol=tolerance, err_msg=name)


def assert_tensors_equal(first, second):
  assert first.vocabulary == second.vocabulary
  assert first.metadata == second.metadata
  for name in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    assert np.array_equal(getattr(first, name), getattr(second, name), equal_nan=True), name


# The tensor itself.


def test_empty_tensor_layout():
  tensor = TransitionTensor.empty(VOCAB, 4, 5, 2, metadata={"seed": 3})
  assert tensor.shape == (3, 4, 3, 5, 2)
  assert tensor.index("jump") == 2
  assert tensor.pairs() == [(m, n) for m in VOCAB for n in VOCAB if m != n]
  np.testing.assert_array_equal(tensor.source_phases, [0, 0.25, 0.5, 0.75])
  np.testing.assert_array_equal(tensor.destination_phases, np.arange(5) / 5)
  assert tensor.fill_fraction() == 0.0 and not tensor.is_complete()
  assert len(tensor.unfilled()[0]) == 6 * 4 * 5 * 2
  assert tensor.source_cell(0.99) == 0 and tensor.destination_cell(0.41) == 2
  assert np.isnan(tensor.duration).all() and tensor.metadata == {"seed": 3}


def test_set_samples_vectorized_and_fill_fraction():
  tensor = TransitionTensor.empty(VOCAB, 2, 2, 1)
  tensor.set_samples(
    ["trot", "jump"],
    [1, "canter"],
    [0, 1],
    [1, 0],
    0,
    alive=[True, False],
    duration=[0.3, np.nan],
    effort=[1.5, np.nan],
    accuracy=[2.0, np.nan],
  )
  assert tensor.filled[0, 0, 1, 1, 0] and tensor.filled[2, 1, 1, 0, 0]
  assert tensor.alive[0, 0, 1, 1, 0] and not tensor.alive[2, 1, 1, 0, 0]
  assert tensor.duration[0, 0, 1, 1, 0] == 0.3
  assert tensor.fill_fraction() == pytest.approx(2 / 24)
  fill_all(tensor)
  assert tensor.is_complete() and len(tensor.unfilled()[0]) == 0


@pytest.mark.parametrize(
  "call, match",
  [
    (lambda t: t.index("gallop"), r"unknown motion 'gallop'.*\['trot', 'canter', 'jump'\]"),
    (lambda t: t.index(5), "out of range"),
    (lambda t: fill(t, "trot", "trot"), "source and destination must differ"),
    (
      lambda t: t.set_samples(0, 1, 2, 0, 0, alive=1, duration=1, effort=1, accuracy=1),
      r"\[0, 2\)",
    ),
    (
      lambda t: t.set_samples(0, 1, 0.5, 0, 0, alive=1, duration=1, effort=1, accuracy=1),
      "integer",
    ),
    (
      lambda t: t.set_samples(0, 1, [0, 0], 0, 0, alive=1, duration=1, effort=1, accuracy=1),
      "twice|more than once",
    ),
    (lambda t: fill(t, 0, 1, effort=0.0), "effort must be finite and > 0"),
    (lambda t: fill(t, 0, 1, duration=-1.0), "duration must be NaN"),
    (lambda t: fill(t, 0, 1, accuracy=-1.0), "accuracy must be finite and >= 0"),
    (lambda t: fill(t, 0, 1, alive=np.ones(3, bool)), "broadcast"),
    (lambda t: t.source_cell(1.0), r"\[0, 1\)"),
  ],
)
def test_tensor_bad_inputs(call, match):
  tensor = TransitionTensor.empty(VOCAB, 2, 2, 1)
  with pytest.raises(ValueError, match=match):
    call(tensor)
  assert not tensor.filled.any()  # a rejected call records nothing


def test_tensor_constructor_validation():
  with pytest.raises(ValueError, match="at least 2 motions"):
    TransitionTensor.empty(("trot",), 2, 2, 1)
  with pytest.raises(ValueError, match="duplicate"):
    TransitionTensor.empty(("trot", "trot"), 2, 2, 1)
  with pytest.raises(ValueError, match="source_cells must be a positive integer"):
    TransitionTensor.empty(VOCAB, 0, 2, 1)
  good = TransitionTensor.empty(VOCAB, 2, 2, 1)
  arrays = {name: getattr(good, name) for name in ("alive", "diverged", "duration")}
  arrays.update(effort=good.effort, accuracy=good.accuracy[..., :1, :], filled=good.filled)
  with pytest.raises(ValueError, match="accuracy must have shape"):
    TransitionTensor(VOCAB, **arrays)
  filled = good.filled.copy()
  filled[1, 0, 1, 0, 0] = True
  arrays.update(accuracy=good.accuracy, filled=filled)
  with pytest.raises(ValueError, match="diagonal"):
    TransitionTensor(VOCAB, **arrays)


# Consolidated outcome Γ.


def test_consolidated_outcome_by_hand():
  tensor = TransitionTensor.empty(("trot", "jump"), 3, 3, 2)
  # Cell (0, 0): Γ = α / e · exp(−Δt) with Δt in seconds, and a fall (Γ = 0).
  tensor.set_samples(
    0, 1, 0, 0, [0, 1], alive=[True, False], duration=[0.5, np.nan], effort=2.0, accuracy=3.0
  )
  # Cell (1, 2): alive but never stabilized (Γ = 0), and a diverged sample (excluded).
  tensor.set_samples(
    0, 1, 1, 2, [0, 1], alive=True, diverged=[False, True], duration=np.nan, effort=1, accuracy=1
  )
  gamma = consolidated_samples(tensor)
  assert gamma[0, 0, 1, 0, 0] == pytest.approx(3.0 / 2.0 * math.exp(-0.5))
  assert gamma[0, 0, 1, 0, 1] == 0.0 and gamma[0, 1, 1, 2, 0] == 0.0
  assert np.isnan(gamma[0, 1, 1, 2, 1]) and np.isnan(gamma[0, 2, 1, 2, 0])  # diverged, unfilled
  tables = quality(tensor)
  assert tables.consolidated[0, 0, 1, 0] == pytest.approx(0.75 * math.exp(-0.5))
  assert tables.samples[0, 1, 1, 2] == 1 and tables.cell_alive_fraction[0, 1, 1, 2] == 1.0
  assert tables.cell_alive_fraction[0, 0, 1, 0] == 0.5 and tables.duration[0, 0, 1, 0] == 0.5
  # Cells with no valid sample: quality 0 and stability 0; the diagonal too.
  assert tables.quality[0, 2, 1, 1] == 0.0 and tables.stability[0, 2, 1, 1] == 0.0
  assert np.isnan(tables.duration[0, 2, 1, 1]) and not tables.quality[0, :, 0].any()

  preferences = Preferences(duration=2.0, effort=0.5, accuracy=0.0)
  gamma = consolidated_samples(tensor, preferences)
  assert gamma[0, 0, 1, 0, 0] == pytest.approx(1.0 / math.sqrt(2.0) * math.exp(-1.0))
  assert quality(tensor, {"duration": 0.0, "effort": 0.0, "accuracy": 1.0}).consolidated[
    0, 0, 1, 0
  ] == pytest.approx(1.5)


def test_preferences_validation():
  assert Preferences() == Preferences(1, 1, 1)
  with pytest.raises(ValueError, match="effort must be finite and >= 0"):
    Preferences(effort=-1)
  with pytest.raises(ValueError, match="unknown preferences"):
    quality(TransitionTensor.empty(VOCAB, 2, 2, 1), {"speed": 1.0})
  with pytest.raises(ValueError, match="delta"):
    quality(TransitionTensor.empty(VOCAB, 2, 2, 1), delta=1.5)
  with pytest.raises(ValueError, match="beta"):
    quality(TransitionTensor.empty(VOCAB, 2, 2, 1), beta=-1)


# Stability ψ and quality Q.


@pytest.mark.parametrize(
  "preferences, beta, delta",
  [(None, 0.015, None), (Preferences(2.0, 0.5, 1.5), 0.3, 2 / 6), (None, 1.0, 0.9)],
)
def test_vectorized_quality_matches_reference(preferences, beta, delta):
  tensor = random_tensor()
  assert 0.0 < tensor.fill_fraction() < 1.0 and tensor.diverged.any()
  vectorized = quality(tensor, preferences, beta, delta)
  reference = quality_reference(tensor, preferences, beta, delta)
  assert_tables_equal(vectorized, reference)
  assert vectorized.variance.max() > 0.1  # the check is not vacuous


@pytest.mark.parametrize("alpha", ["sum", "mean"])
@pytest.mark.parametrize("variance_over", ["valid", "alive"])
def test_alpha_and_variance_definitions_match_reference(alpha, variance_over):
  tensor = random_tensor()
  vectorized = quality(tensor, alpha=alpha, variance_over=variance_over)
  reference = quality_reference(tensor, alpha=alpha, variance_over=variance_over)
  assert_tables_equal(vectorized, reference)
  assert (vectorized.alpha, vectorized.variance_over) == (alpha, variance_over)
  # Not vacuous: each definition changes the tables.
  other = quality(tensor, alpha="mean" if alpha == "sum" else "sum", variance_over=variance_over)
  assert not np.allclose(other.quality, vectorized.quality)
  spread = quality(
    tensor, alpha=alpha, variance_over="alive" if variance_over == "valid" else "valid"
  )
  assert not np.allclose(spread.variance, vectorized.variance)


def test_uneven_grid_matches_reference():
  tensor = TransitionTensor.empty(("a", "b"), 5, 7, 2)
  rng = np.random.default_rng(1)
  shape = (5, 7, 2)
  fill(tensor, "a", "b", alive=rng.random(shape) > 0.4, accuracy=rng.uniform(0, 5, shape))
  fill(tensor, "b", "a", duration=rng.uniform(0, 3, shape), effort=rng.uniform(0.2, 2, shape))
  assert_tables_equal(quality(tensor, delta=0.3), quality_reference(tensor, delta=0.3))
  assert quality(tensor, delta=0.3).radius == (2, 2)


def test_neighbourhood_wraps_around_both_phase_axes():
  tensor = fill_all(TransitionTensor.empty(VOCAB, 6, 6, 1))
  # One fall, at the last cell of both axes: φ = 5/6, ω = 5/6.
  fill_one = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  tensor.set_samples("trot", "jump", 5, 5, 0, **fill_one)
  tables = quality(tensor)
  alive = tables.alive_fraction[0, :, 2, :]
  # Cell (0, 0) sees (5, 5) across both edges; (0, 1) sees it across φ, (1, 0) across ω.
  for i, j in [(0, 0), (0, 4), (4, 0), (5, 5), (0, 5), (5, 0)]:
    assert alive[i, j] == pytest.approx(8 / 9), (i, j)
  assert alive[2, 2] == 1.0 and alive[0, 1] == 1.0 and alive[3, 5] == 1.0
  assert tables.variance[0, 0, 2, 0] > 0.0 and tables.variance[0, 2, 2, 2] == 0.0
  assert tables.alive_fraction[0, :, 1, :].min() == 1.0  # other pairs untouched
  assert_tables_equal(tables, quality_reference(tensor))


def test_constant_outcome_neighbourhood():
  tensor = TransitionTensor.empty(("a", "b"), 4, 4, 4)
  # Accuracy 0: every valid sample's Γ is 0, fallen or not, so the variance is 0 and the
  # stability is the alive fraction. Diverged samples count nowhere.
  rng = np.random.default_rng(2)
  shape = (4, 4, 4)
  alive = rng.random(shape) > 0.5
  diverged = rng.random(shape) < 0.2
  fill(tensor, "a", "b", alive=alive, accuracy=0.0, diverged=diverged)
  tables = quality(tensor, beta=10.0)
  assert np.all(tables.variance[0, :, 1, :] == 0.0)
  np.testing.assert_allclose(tables.stability[0, :, 1, :], tables.alive_fraction[0, :, 1, :])
  valid = ~diverged
  # With P = Q = 4 and k = 1, cell (0, 0) sees cells {3, 0, 1} x {3, 0, 1}.
  near = np.zeros((4, 4), bool)
  near[np.ix_([3, 0, 1], [3, 0, 1])] = True
  expected = (alive & valid)[near].sum() / valid[near].sum()
  assert tables.alive_fraction[0, 0, 1, 0] == pytest.approx(expected)
  assert np.all(tables.quality == 0.0)


def test_stability_formula():
  tensor = TransitionTensor.empty(("a", "b"), 3, 3, 2)
  fill(tensor, "a", "b", accuracy=np.array([1.0, 3.0]))  # Γ ∈ {e^−0.5, 3 e^−0.5}, half each
  tables = quality(tensor, beta=0.5)
  variance = (math.exp(-0.5)) ** 2  # ((3 − 1) / 2 · e^−0.5)²
  assert tables.variance[0, 1, 1, 1] == pytest.approx(variance)
  assert tables.stability[0, 1, 1, 1] == pytest.approx(math.exp(-0.5 * variance))
  assert tables.quality[0, 1, 1, 1] == pytest.approx(math.exp(-0.5 * variance) * 2 * math.exp(-0.5))


# Queries.


def planted(best=(4, 2), pair=("trot", "jump")):
  """All alive and alike, but one cell of `pair` has 3x the accuracy."""
  tensor = fill_all(TransitionTensor.empty(VOCAB, 8, 6, 2), accuracy=1.0)
  tensor.set_samples(*pair, *best, [0, 1], alive=True, duration=0.5, effort=1.0, accuracy=3.0)
  return tensor


def test_best_transition_and_top_k_find_the_planted_cell():
  tensor = planted()
  best = best_transition(tensor, "trot", "jump")
  assert (best.source_cell, best.destination_cell) == (4, 2)
  assert best.source_phase == 0.5 and best.destination_phase == pytest.approx(2 / 6)
  assert best.source == "trot" and best.destination == "jump" and best.selection == "quality"
  assert best.alive_fraction == 1.0 and best.duration == 0.5 and best.accuracy == 3.0
  assert best.outcome == pytest.approx(3 * math.exp(-0.5))
  ranked = top_k(tensor, "trot", "jump", 10)
  assert ranked[0] == best and len(ranked) == 10
  scores = [t.quality for t in ranked]
  assert scores == sorted(scores, reverse=True)
  tables = quality(tensor)
  assert scores[-1] >= np.sort(tables.quality[0, :, 2, :].ravel())[-10]
  # Tables work as well as the tensor, and preferences must agree with them.
  assert best_transition(tables, "trot", "jump") == best
  with pytest.raises(ValueError, match="computed with"):
    best_transition(tables, "trot", "jump", preferences=Preferences(duration=2.0))


def test_best_reachable_respects_the_wait():
  tensor = planted(best=(4, 2))  # the best source phase is 4 / 8 = 0.5
  period = 0.8
  # From phase 0.9: 0.5 comes round after 0.6 of a cycle, 0.48 s.
  within = best_reachable(tensor, "trot", "jump", 0.9, 0.3, period_s=period)
  assert within.wait_s <= 0.3 and within.source_cell != 4
  assert within.wait_s == pytest.approx(((within.source_phase - 0.9) % 1.0) * period)
  everything = best_reachable(tensor, "trot", "jump", 0.9, 10.0, period_s=period)
  assert everything.source_cell == 4 and everything.wait_s == pytest.approx(0.6 * period)
  # Wrap-around: phase 0 (cell 0) is 0.1 of a cycle after 0.9; ties go to the shortest wait.
  uniform = fill_all(TransitionTensor.empty(VOCAB, 8, 6, 1))
  first = best_reachable(uniform, "trot", "jump", 0.9, 10.0, period_s=period)
  assert first.source_cell == 0 and first.wait_s == pytest.approx(0.1 * period)
  exact = best_reachable(uniform, "trot", "jump", 0.375, 0.0, period_s=period)
  assert exact.source_cell == 3 and exact.wait_s == 0.0
  # The built-in motion's period by default (trot: 0.48 s).
  assert best_reachable(tensor, "trot", "jump", 0.5, 0.0).source_cell == 4
  with pytest.raises(ValueError, match="next comes in"):
    best_reachable(tensor, "trot", "jump", 0.01, 0.01, period_s=period)
  with pytest.raises(ValueError, match="max_wait_s must be >= 0"):
    best_reachable(tensor, "trot", "jump", 0.5, -0.1)
  with pytest.raises(ValueError, match=r"\[0, 1\)"):
    best_reachable(tensor, "trot", "jump", 1.0, 0.1)


def test_ablation_selections_choose_their_tables_argmax():
  tensor = fill_all(TransitionTensor.empty(VOCAB, 8, 8, 2), accuracy=1.0)
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  # A fine outcome at (2, 2) amid falls: outcome picks it, quality and stability avoid it.
  for i, j in [(1, 1), (1, 2), (1, 3), (2, 1), (2, 3), (3, 1), (3, 2), (3, 3)]:
    tensor.set_samples("canter", "jump", i, j, [0, 1], **dead)
  tensor.set_samples("canter", "jump", 2, 2, [0, 1], alive=True, duration=0, effort=1, accuracy=2)
  tables = quality(tensor)
  chosen = {}
  for selection, table in [
    ("quality", tables.quality),
    ("outcome", tables.consolidated),
    ("stability", tables.stability),
  ]:
    pick = best_transition(tables, "canter", "jump", selection=selection)
    scores = table[1, :, 2, :]
    assert scores[pick.source_cell, pick.destination_cell] == scores.max()
    assert pick.selection == selection
    ranked = top_k(tables, "canter", "jump", 3, selection=selection)
    assert ranked[0] == pick
    chosen[selection] = (pick.source_cell, pick.destination_cell)
  assert chosen["outcome"] == (2, 2) and chosen["quality"] != (2, 2) != chosen["stability"]
  # Random: reproducible with the generator; best_reachable switches at once.
  first = best_transition(
    tables, "canter", "jump", selection="random", rng=np.random.default_rng(5)
  )
  again = best_transition(
    tables, "canter", "jump", selection="random", rng=np.random.default_rng(5)
  )
  assert first == again and first.selection == "random"
  now = best_reachable(
    tables, "canter", "jump", 0.49, 0.2, selection="random", rng=np.random.default_rng(0)
  )
  assert now.wait_s == 0.0 and now.source_cell == 4
  with pytest.raises(ValueError, match="numpy.random.Generator"):
    best_transition(tables, "canter", "jump", selection="random")
  with pytest.raises(ValueError, match="selection must be one of"):
    best_transition(tables, "canter", "jump", selection="best")
  with pytest.raises(ValueError, match="top_k ranks by"):
    top_k(tables, "canter", "jump", 3, selection="random")


def lucky_cell_tensor():
  """Everywhere safe and alike (Γ = e^−0.5), except a 3×3 block round (2, 2) of canter→jump
  where half the samples fell; its centre's own four samples all survived, fast and
  accurate (Γ = 2): the luck of a fine grid."""
  tensor = fill_all(TransitionTensor.empty(VOCAB, 8, 8, 4), accuracy=1.0)
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  for i, j in [(1, 1), (1, 2), (1, 3), (2, 1), (2, 3), (3, 1), (3, 2), (3, 3)]:
    tensor.set_samples("canter", "jump", i, j, [0, 1], **dead)
  tensor.set_samples(
    "canter", "jump", 2, 2, [0, 1, 2, 3], alive=True, duration=0, effort=1, accuracy=2
  )
  return tensor


def test_cautious_quality_passes_over_a_lucky_cell():
  # Q trusts the centre's own Γ; Q̃ no further than its block's mean.
  tables = quality(lucky_cell_tensor())
  safe = math.exp(-0.5)
  near_alive = (4 + 8 * 2) / 36
  near_gamma = (4 * 2 + 8 * 2 * safe) / 36
  assert tables.alive_fraction[1, 2, 2, 2] == pytest.approx(near_alive)
  assert tables.neighbourhood_consolidated[1, 2, 2, 2] == pytest.approx(near_gamma)
  assert tables.cautious_quality[1, 2, 2, 2] == pytest.approx(
    tables.stability[1, 2, 2, 2] * near_gamma
  )
  # Far from the block, the neighbourhood's mean is the cell's own.
  assert tables.neighbourhood_consolidated[1, 6, 2, 6] == pytest.approx(safe)
  assert best_transition(tables, "canter", "jump").source_cell == 2
  cautious = best_transition(tables, "canter", "jump", selection="cautious")
  assert cautious.selection == "cautious"
  assert min(abs(cautious.source_cell - 2), abs(cautious.destination_cell - 2)) >= 2
  assert top_k(tables, "canter", "jump", 1, selection="cautious")[0] == cautious


def test_cautious_quality_keeps_a_cells_own_falls():
  # The other way round: a cell whose own samples half fell, amid fast, safe neighbours
  # (Γ = 1 each). Its neighbourhood's mean (0.94) hides the falls; the minimum does not.
  tensor = fill_all(TransitionTensor.empty(VOCAB, 8, 8, 4), accuracy=1.0)
  for i, j in [(1, 1), (1, 2), (1, 3), (2, 1), (2, 3), (3, 1), (3, 2), (3, 3)]:
    tensor.set_samples(
      "canter", "jump", i, j, [0, 1, 2, 3], alive=True, duration=0, effort=1, accuracy=1
    )
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  tensor.set_samples("canter", "jump", 2, 2, [0, 1], **dead)
  tensor.set_samples("canter", "jump", 2, 2, [2, 3], alive=True, duration=0, effort=1, accuracy=1)
  tables = quality(tensor)
  assert tables.neighbourhood_consolidated[1, 2, 2, 2] == pytest.approx(34 / 36)
  assert tables.consolidated[1, 2, 2, 2] == pytest.approx(0.5)
  assert tables.cautious_quality[1, 2, 2, 2] == pytest.approx(tables.stability[1, 2, 2, 2] * 0.5)
  cautious = best_transition(tables, "canter", "jump", selection="cautious")
  assert (cautious.source_cell, cautious.destination_cell) != (2, 2)
  assert tables.cell_alive_fraction[1, cautious.source_cell, 2, cautious.destination_cell] == 1.0


def test_query_bad_inputs():
  tensor = planted()
  with pytest.raises(ValueError, match=r"unknown motion 'gallop'.*'trot'"):
    best_transition(tensor, "trot", "gallop")
  with pytest.raises(ValueError, match="same motion 'trot'"):
    best_transition(tensor, "trot", "trot")
  with pytest.raises(ValueError, match="same motion"):
    plan_route(tensor, "jump", "jump")
  with pytest.raises(ValueError, match=r"k must be an integer in \[1, 48\]"):
    top_k(tensor, "trot", "jump", 0)
  with pytest.raises(ValueError, match="TransitionTensor or QualityTables"):
    best_transition({"trot": 1}, "trot", "jump")
  custom = fill_all(TransitionTensor.empty(("hop", "skip"), 2, 2, 1))
  with pytest.raises(ValueError, match="pass period_s"):
    best_reachable(custom, "hop", "skip", 0.0, 0.1)


def test_plan_route_detours_around_an_unreliable_edge():
  tensor = fill_all(TransitionTensor.empty(VOCAB, 4, 4, 5))
  # trot -> jump: 1 in 5 survives, everywhere; trot -> canter -> jump always does.
  alive = np.zeros((4, 4, 5), bool)
  alive[..., 0] = True
  fill(tensor, "trot", "jump", alive=alive)
  route = plan_route(tensor, "trot", "jump")
  assert [(t.source, t.destination) for t in route] == [("trot", "canter"), ("canter", "jump")]
  assert route[0].alive_fraction == 1.0
  # Reliable again: direct, one hop.
  fill(tensor, "trot", "jump", alive=True)
  route = plan_route(tensor, "trot", "jump")
  assert [(t.source, t.destination) for t in route] == [("trot", "jump")]
  assert route[0] == best_transition(tensor, "trot", "jump")
  # Nothing survives anywhere out of trot: no route.
  for destination in ("canter", "jump"):
    fill(tensor, "trot", destination, alive=False, duration=np.nan)
  with pytest.raises(ValueError, match="no route from 'trot' to 'jump'"):
    plan_route(tensor, "trot", "jump")
  with pytest.raises(ValueError, match="quality >= 100"):
    plan_route(tensor, "canter", "jump", min_quality=100.0)


def test_plan_route_within_a_time_budget():
  tensor = fill_all(TransitionTensor.empty(VOCAB, 4, 4, 5))
  alive = np.zeros((4, 4, 5), bool)
  alive[..., 0] = True
  fill(tensor, "trot", "jump", alive=alive)
  (hop, last) = plan_route(tensor, "trot", "jump")  # the detour, when time is no object
  periods = {"trot": 0.5, "canter": 2.0, "jump": 0.5}
  # Half a trot cycle's wait, the hops, 1.5 canter cycles, a jump cycle to settle.
  expected = 0.25 + hop.wait_s + hop.duration + 1.5 * 2.0 + last.wait_s + last.duration + 0.5
  assert route_seconds([hop, last], periods) == pytest.approx(expected)
  from tmt_dmc.tensor import queries, transitions

  assert queries.SETTLE_WINDOW_MAX_S == transitions.STABLE_WINDOW_MAX_S
  # Playing the canter for 1.5 of its 2 s cycles does not fit 2 s: the direct edge it is.
  (direct,) = plan_route(tensor, "trot", "jump", periods=periods, max_seconds=2.0)
  assert (direct.source, direct.destination) == ("trot", "jump")
  route = plan_route(tensor, "trot", "jump", periods=periods, max_seconds=expected + 0.01)
  assert [(t.source, t.destination) for t in route] == [("trot", "canter"), ("canter", "jump")]
  with pytest.raises(ValueError, match="needs periods"):
    plan_route(tensor, "trot", "jump", max_seconds=2.0)
  with pytest.raises(ValueError, match="no period for"):
    plan_route(tensor, "trot", "jump", periods={"trot": 0.5}, max_seconds=2.0)
  with pytest.raises(ValueError, match="max_seconds"):
    plan_route(tensor, "trot", "jump", periods=periods, max_seconds=0.0)


def test_plan_route_by_measured_reliability(tmp_path):
  tensor = fill_all(TransitionTensor.empty(VOCAB, 4, 4, 5))  # every edge survives: direct
  assert len(plan_route(tensor, "trot", "jump")) == 1
  # Measured: trot -> jump fails a tenth of the time, the detour never does.
  measured = {("trot", "jump"): 0.9, ("trot", "canter"): 1.0, ("canter", "jump"): 1.0}
  route = plan_route(tensor, "trot", "jump", reliability=measured)
  assert [(t.source, t.destination) for t in route] == [("trot", "canter"), ("canter", "jump")]
  # A detour is no better when a hop of it is measured as unreliable as the direct edge.
  measured[("canter", "jump")] = 0.9
  assert len(plan_route(tensor, "trot", "jump", reliability=measured)) == 1
  with pytest.raises(ValueError, match="motion names"):
    plan_route(tensor, "trot", "jump", reliability={("trot", "sit"): 0.5})
  with pytest.raises(ValueError, match=r"in \[0, 1\]"):
    plan_route(tensor, "trot", "jump", reliability={("trot", "jump"): 1.5})
  # From a tensor.evaluate JSON.
  from tmt_dmc.tensor.success import load_reliability

  path = tmp_path / "evaluate.json"
  path.write_text(json.dumps({"success": {"trot:jump": 0.9, "canter:jump": 1.0}}))
  assert load_reliability(path, VOCAB) == {("trot", "jump"): 0.9, ("canter", "jump"): 1.0}
  path.write_text(json.dumps({"success": {"trot:sit": 0.9}}))
  with pytest.raises(ValueError, match="not of the vocabulary"):
    load_reliability(path, VOCAB)
  path.write_text("[1, 2]")
  with pytest.raises(ValueError, match="tensor.evaluate"):
    load_reliability(path, VOCAB)


def test_edge_cost():
  edge = best_transition(planted(), "trot", "jump")
  assert edge_cost(edge, edge.quality) == pytest.approx(-math.log(edge.alive_fraction) + 1e-3)
  assert edge_cost(edge, 2 * edge.quality, tie_break=0.1) == pytest.approx(0.15)


# Storage.


def partial_tensor():
  tensor = random_tensor(seed=3, cells=4, repetitions=2)
  tensor.metadata.update(templates={"trot": "aa", "canter": "bb", "jump": "cc"}, seed=7, beta=0.015)
  return tensor


def test_storage_round_trip(tmp_path):
  tensor = partial_tensor()
  path = tmp_path / "tensor.npz"
  storage.save(tensor, path)
  loaded = storage.load(path, expected_templates={"trot": "aa", "jump": "cc", "sit": "zz"})
  assert_tensors_equal(loaded, tensor)
  assert 0 < loaded.fill_fraction() < 1
  assert_tables_equal(quality(loaded), quality(tensor), tolerance=0)
  assert os.listdir(tmp_path) == ["tensor.npz"]


def test_failing_save_leaves_nothing_behind(tmp_path, monkeypatch):
  path = tmp_path / "tensor.npz"
  storage.save(partial_tensor(), path)
  before = path.read_bytes()

  def broken(*args, **kwargs):
    raise OSError("disk full")

  monkeypatch.setattr(np, "savez_compressed", broken)
  with pytest.raises(OSError, match="disk full"):
    storage.save(fill_all(TransitionTensor.empty(VOCAB, 2, 2, 1)), path)
  assert os.listdir(tmp_path) == ["tensor.npz"] and path.read_bytes() == before
  with pytest.raises(ValueError, match="JSON-serializable"):
    storage.save(TransitionTensor.empty(VOCAB, 2, 2, 1, metadata={"bad": object()}), path)
  assert os.listdir(tmp_path) == ["tensor.npz"]


def test_load_rejects_damaged_files(tmp_path):
  path = tmp_path / "tensor.npz"
  storage.save(partial_tensor(), path)
  data = path.read_bytes()
  truncated = tmp_path / "truncated.npz"
  truncated.write_bytes(data[: len(data) // 2])
  with pytest.raises(ValueError, match="truncated.npz.*not readable"):
    storage.load(truncated)
  garbage = tmp_path / "garbage.npz"
  garbage.write_bytes(b"not a zip at all" * 10)
  with pytest.raises(ValueError, match="garbage.npz.*transition tensor"):
    storage.load(garbage)
  with pytest.raises(FileNotFoundError):
    storage.load(tmp_path / "absent.npz")

  arrays = dict(np.load(path))
  lacking = tmp_path / "lacking.npz"
  np.savez(lacking, **{k: v for k, v in arrays.items() if k != "accuracy"})
  with pytest.raises(ValueError, match=r"lacking.npz: missing arrays \['accuracy'\]"):
    storage.load(lacking)
  headless = tmp_path / "headless.npz"
  np.savez(headless, **{k: v for k, v in arrays.items() if k != "header"})
  with pytest.raises(ValueError, match="no 'header'"):
    storage.load(headless)
  old = tmp_path / "old.npz"
  header = str(arrays["header"]).replace('"format_version": 1', '"format_version": 0')
  np.savez(old, **{**arrays, "header": np.array(header)})
  with pytest.raises(ValueError, match="old.npz: format version 0.*version 1"):
    storage.load(old)
  misshapen = tmp_path / "misshapen.npz"
  np.savez(misshapen, **{**arrays, "effort": arrays["effort"][:, :1]})
  with pytest.raises(ValueError, match=r"'effort' has shape \(3, 1, 3, 4, 2\).*\(3, 4, 3, 4, 2\)"):
    storage.load(misshapen)


def test_load_names_the_motions_whose_templates_changed(tmp_path):
  path = tmp_path / "tensor.npz"
  storage.save(partial_tensor(), path)
  installed = {"trot": "aa", "canter": "b2", "jump": "c2"}
  with pytest.raises(ValueError) as error:
    storage.load(path, expected_templates=installed)
  message = str(error.value)
  assert "canter (tensor built with 'bb', installed 'b2')" in message
  assert "jump (tensor built with 'cc', installed 'c2')" in message
  assert "trot (" not in message
  assert "python -m tmt_dmc.tensor.build --vocab=trot,canter,jump" in message
  assert str(path) in message


def restrict(tensor, sources):
  """A copy of `tensor` with only the samples out of the `sources` (indices) filled."""
  chunk = TransitionTensor.empty(
    tensor.vocabulary, *tensor.shape[1:2], *tensor.shape[3:], metadata=tensor.metadata
  )
  keep = tensor.filled.copy()
  keep[[k for k in range(len(tensor.vocabulary)) if k not in sources]] = False
  for name in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    getattr(chunk, name)[keep] = getattr(tensor, name)[keep]
  return chunk


def test_merge_update_and_resume_chunk_by_chunk(tmp_path):
  path = tmp_path / "tensor.npz"
  whole = partial_tensor()
  layout = (VOCAB, 4, 4, 2)
  metadata = dict(whole.metadata)
  first = storage.resume(path, *layout, metadata=metadata)
  assert not first.filled.any()
  # Two chunks: the samples out of trot, then the rest.
  chunks = [restrict(whole, source) for source in ([0], [1, 2])]
  storage.update(path, chunks[0])
  resumed = storage.resume(path, *layout, metadata=metadata)
  assert resumed.filled[0].any() and not resumed.filled[1:].any()
  merged = storage.update(path, chunks[1], expected_templates=whole.metadata["templates"])
  assert_tensors_equal(merged, whole)
  assert_tensors_equal(storage.load(path), whole)
  # Conflicting samples need overwrite=True; other layouts are refused.
  conflict = whole.copy()
  conflict.accuracy[conflict.filled & conflict.alive] += 1.0
  with pytest.raises(ValueError, match="different outcomes"):
    storage.merge(whole, conflict)
  assert_tensors_equal(storage.merge(whole, conflict, overwrite=True), conflict)
  with pytest.raises(ValueError, match="layouts differ"):
    storage.merge(whole, TransitionTensor.empty(VOCAB, 4, 4, 3))
  with pytest.raises(ValueError, match="delete it to start over"):
    storage.resume(path, VOCAB, 6, 4, 2)
  stale = whole.copy()
  stale.metadata["templates"] = {"trot": "aa", "canter": "zz", "jump": "cc"}
  with pytest.raises(ValueError, match=r"template hashes differ for \['canter'\]"):
    storage.merge(whole, stale)


def test_selection_truth_scores_each_pick_on_the_held_out_tensor():
  from tmt_dmc.tensor.success import compare_selections

  # The lucky cell, and a held-out tensor where that cell falls half the time: Q's pick
  # scores 0.5 there, Q̃'s (a safe cell) 1.0.
  tensor = lucky_cell_tensor()
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  truth = fill_all(TransitionTensor.empty(VOCAB, 8, 8, 4), accuracy=1.0)
  truth.set_samples("canter", "jump", 2, 2, [0, 1], **dead)
  results, alive = compare_selections(tensor, truth, ["quality", "cautious"])
  assert alive[1, 2, 2, 2] == 0.5
  picked = results["quality"]["pairs"]["canter:jump"]
  assert picked["cell"] == [2, 2] and picked["in_sample_alive"] == 1.0
  assert picked["held_out_alive"] == 0.5 and results["quality"]["min"] == 0.5
  assert results["cautious"]["pairs"]["canter:jump"]["held_out_alive"] == 1.0
  assert results["cautious"]["min"] == 1.0
  with pytest.raises(ValueError, match="vocabulary and grid"):
    compare_selections(tensor, TransitionTensor.empty(VOCAB, 6, 8, 4), ["quality"])


# The verified quality: the best cells re-measured on fresh samples.


def verification_of(tensor, repetitions=4):
  return TransitionTensor.empty(
    tensor.vocabulary,
    tensor.source_cells,
    tensor.destination_cells,
    repetitions,
    metadata={"verifies": tensor.fingerprint()},
  )


def test_verified_quality_measures_a_lucky_cell_on_its_fresh_samples():
  tensor = lucky_cell_tensor()
  fresh = verification_of(tensor)
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  # Fresh samples of the lucky cell: half fall, half settle in 0.5 s.
  fresh.set_samples("canter", "jump", 2, 2, [0, 1], **dead)
  fresh.set_samples("canter", "jump", 2, 2, [2, 3], alive=True, duration=0.5, effort=1, accuracy=1)
  # A cell with only some fresh samples is not verified.
  fresh.set_samples("canter", "jump", 5, 5, [0], alive=True, duration=0.0, effort=1, accuracy=9)
  tables = quality(tensor, verification=fresh)
  assert tables.verified.sum() == 1 and tables.verified[1, 2, 2, 2]
  assert tables.verified_consolidated[1, 2, 2, 2] == pytest.approx(math.exp(-0.5) / 2)
  assert math.isnan(tables.verified_consolidated[1, 5, 2, 5])
  assert tables.verified_quality[1, 2, 2, 2] == pytest.approx(
    tables.stability[1, 2, 2, 2] * math.exp(-0.5) / 2
  )
  np.testing.assert_array_equal(tables.verified_quality[0], tables.quality[0])
  assert best_transition(tables, "canter", "jump").source_cell == 2  # Q still takes it
  verified = best_transition(tables, "canter", "jump", selection="verified")
  assert (verified.source_cell, verified.destination_cell) != (2, 2)
  assert not verified.verified and verified.verified_outcome is None
  lucky = best_transition(tables, "canter", "jump")
  assert lucky.verified and lucky.verified_outcome == pytest.approx(math.exp(-0.5) / 2)
  # Without a verification, the selection says what to run.
  with pytest.raises(ValueError, match="tmt_dmc.tensor.verify --vocab=trot,canter,jump"):
    best_transition(quality(tensor), "canter", "jump", selection="verified")


def test_verified_quality_matches_reference():
  tensor = random_tensor(cells=5)
  fresh = verification_of(tensor, repetitions=3)
  rng = np.random.default_rng(4)
  for m, n in tensor.pairs():
    for i, j in rng.integers(0, 5, size=(4, 2)):
      count = int(rng.integers(1, 4))  # 1 or 2 of 3: not verified; 3: verified
      alive = rng.random(count) > 0.4
      fresh.set_samples(
        m,
        n,
        i,
        j,
        np.arange(count),
        alive=alive,
        diverged=rng.random(count) < 0.2,
        duration=np.where(alive, rng.uniform(0.1, 2.0, count), np.nan),
        effort=rng.uniform(0.5, 3.0, count),
        accuracy=rng.uniform(0.0, 20.0, count),
      )
  for preferences, alpha in ((None, "mean"), (Preferences(2.0, 0.5, 1.5), "mean"), (None, "sum")):
    vectorized = quality(tensor, preferences, verification=fresh, alpha=alpha)
    reference = quality_reference(tensor, preferences, verification=fresh, alpha=alpha)
    assert 0 < vectorized.verified.sum() < fresh.filled.any(axis=-1).sum()  # not vacuous
    np.testing.assert_array_equal(vectorized.verified, reference.verified)
    for name in ("verified_consolidated", "verified_quality"):
      np.testing.assert_allclose(
        getattr(vectorized, name), getattr(reference, name), rtol=0, atol=1e-9, err_msg=name
      )


def test_verification_must_be_of_the_same_tensor():
  tensor = lucky_cell_tensor()
  with pytest.raises(ValueError, match="grid"):
    quality(tensor, verification=TransitionTensor.empty(VOCAB, 6, 8, 4))
  fresh = verification_of(tensor)
  changed = tensor.copy()
  changed.set_samples("trot", "jump", 0, 0, 0, alive=False, duration=np.nan, effort=1, accuracy=1)
  with pytest.raises(ValueError, match="fingerprint .* rebuilt or changed since"):
    quality(changed, verification=fresh)
  assert tensor.fingerprint() == lucky_cell_tensor().fingerprint() != changed.fingerprint()


def test_verification_candidates_are_each_pairs_best_unverified_cells():
  from tmt_dmc.tensor import resampling

  tensor = lucky_cell_tensor()
  fresh = verification_of(tensor)
  tables = quality(tensor, verification=fresh)
  cells = resampling.candidates(tables, max_cells=3, cells_per_round=2)
  assert len(cells) == 6 * 2  # every pair's argmax is unverified
  canter_jump = [cell[1::2] for cell in cells if cell[0] == 1 and cell[2] == 2]
  assert canter_jump[0] == [2, 2]  # Q's argmax first
  order = np.argsort(-tables.quality[1, :, 2, :].ravel(), kind="stable")
  assert canter_jump[1] == list(divmod(int(order[1]), 8))
  # Verify canter→jump's lucky cell and find it bad: its next round goes on down Q;
  # with the argmax verified and good, a pair is done.
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  fresh.set_samples("canter", "jump", 2, 2, [0, 1, 2, 3], **dead)
  for m, n in tensor.pairs():
    if (m, n) != ("canter", "jump"):
      i, j = (
        best_transition(tables, m, n).source_cell,
        best_transition(tables, m, n).destination_cell,
      )
      fresh.set_samples(m, n, i, j, [0, 1, 2, 3], alive=True, duration=0, effort=1, accuracy=2)
  tables = quality(tensor, verification=fresh)
  cells = resampling.candidates(tables, max_cells=3, cells_per_round=4)
  assert [cell[0::2] for cell in cells] == [[1, 2], [1, 2]]  # the budget leaves two
  assert [2, 2] not in [cell[1::2] for cell in cells]
  assert resampling.candidates(tables, max_cells=1, cells_per_round=4) == []


# The destination speed of each sample, and tables per part of the speed range.


def speed_tensor():
  """trot→jump: cell (1, 1) is safe at the jump's slow speeds and falls at its fast ones,
  cell (3, 3) the other way round; every other cell settles slowly."""
  from tmt_dmc import motions
  from tmt_dmc.sim.env import directive_range

  tensor = fill_all(TransitionTensor.empty(("trot", "jump"), 4, 4, 4), duration=2.0)
  low, high = directive_range(motions.get("jump"))
  slow, fast = low[0] + 0.1, high[0] - 0.1
  speeds = np.array([slow, slow, fast, fast])
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  good = dict(alive=True, duration=0.0, effort=1.0, accuracy=1.0)
  for (i, j), fast_ok in (((1, 1), False), ((3, 3), True)):
    tensor.set_samples("trot", "jump", i, j, [0, 1], speed=slow, **(dead if fast_ok else good))
    tensor.set_samples("trot", "jump", i, j, [2, 3], speed=fast, **(good if fast_ok else dead))
  return tensor, speeds, (slow, fast)


def test_speeds_are_recorded_saved_merged_and_fingerprinted(tmp_path):
  from tmt_dmc.tensor.transition_tensor import FIELDS

  plain = lucky_cell_tensor()
  assert plain.speed is None
  digest = __import__("hashlib").sha256()
  for name in FIELDS:
    digest.update(np.ascontiguousarray(getattr(plain, name)).tobytes())
  assert plain.fingerprint() == digest.hexdigest()[:16]  # unchanged for tensors without speeds
  tensor, _, (slow, fast) = speed_tensor()
  assert tensor.speed[0, 1, 1, 1].tolist() == [slow, slow, fast, fast]
  assert np.isnan(tensor.speed[0, 0, 1, 0]).all()  # filled without a speed
  storage.save(tensor, tmp_path / "t.npz")
  loaded = storage.load(tmp_path / "t.npz")
  np.testing.assert_array_equal(loaded.speed, tensor.speed)
  assert loaded.fingerprint() == tensor.fingerprint() != restrict_nothing(tensor)
  storage.save(plain, tmp_path / "p.npz")
  assert storage.load(tmp_path / "p.npz").speed is None
  half = TransitionTensor.empty(("trot", "jump"), 4, 4, 4)
  half.set_samples(
    "trot", "jump", 1, 1, [0, 1, 2, 3], speed=2.0, alive=True, duration=0.0, effort=1, accuracy=1
  )
  merged = storage.merge(
    fill_all(TransitionTensor.empty(("trot", "jump"), 4, 4, 4)), half, overwrite=True
  )
  assert merged.speed[0, 1, 1, 1].tolist() == [2.0] * 4 and np.isnan(merged.speed[0, 0, 1, 0]).all()


def restrict_nothing(tensor):
  copy = tensor.copy()
  copy.speed = None
  return copy.fingerprint()


def test_tables_per_speed_bin_pick_the_cell_of_the_speed_asked():
  from tmt_dmc.tensor.quality import restrict, speed_bin_masks

  tensor, _, _ = speed_tensor()
  masks = speed_bin_masks(tensor, 2)
  assert masks.shape == (2,) + tensor.shape
  assert masks[0, 0, 1, 1, 1].tolist() == [True, True, False, False]
  assert masks[1, 0, 1, 1, 1].tolist() == [False, False, True, True]
  assert masks[:, 1, :, 0].all()  # into trot: no speeds recorded, so in every bin
  slow_tables, fast_tables = (quality(restrict(tensor, mask)) for mask in masks)
  assert best_transition(slow_tables, "trot", "jump").source_cell == 1
  assert best_transition(fast_tables, "trot", "jump").source_cell == 3
  wide = speed_bin_masks(tensor, 4, reach=1)
  # The slow samples lie in bin 0 of 4, the fast ones in bin 3: bins 0-1 and 2-3 reach them.
  assert [wide[b, 0, 1, 1, 1].tolist() for b in range(4)] == [[True, True, False, False]] * 2 + [
    [False, False, True, True]
  ] * 2
  with pytest.raises(ValueError, match="records no destination speeds"):
    speed_bin_masks(lucky_cell_tensor(), 2)
  with pytest.raises(ValueError, match="sample_mask must be a bool array"):
    restrict(tensor, masks[0, ..., 0])


def test_weighted_quality_is_the_plain_one_at_unit_weights_and_restrict_at_zero():
  from tmt_dmc.tensor.quality import restrict, speed_bin_masks, speed_weights

  tensor, _, _ = speed_tensor()
  fields = ("quality", "cautious_quality", "stability", "consolidated", "alive_fraction")
  plain, unit = quality(tensor), quality(tensor, weights=np.ones(tensor.shape))
  for name in fields + ("duration", "samples"):
    np.testing.assert_array_equal(getattr(unit, name), getattr(plain, name))
  masks = speed_bin_masks(tensor, 2)
  for mask, weights in zip(masks, speed_weights(tensor, 2, outside=0.0), strict=True):
    hard, weighted = quality(restrict(tensor, mask)), quality(tensor, weights=weights)
    for name in fields + ("samples",):
      np.testing.assert_allclose(getattr(weighted, name), getattr(hard, name), atol=1e-12)
  # In between, by hand: cell (1, 1) of trot→jump has two good slow samples (Γ = 1) and two
  # fast falls (Γ = 0); the slow bin weighs the falls w.
  w = 0.25
  slow = quality(tensor, weights=speed_weights(tensor, 2, outside=w)[0])
  assert slow.consolidated[0, 1, 1, 1] == pytest.approx(2 / (2 + 2 * w))
  assert slow.cell_alive_fraction[0, 1, 1, 1] == pytest.approx(2 / (2 + 2 * w))
  assert slow.samples[0, 1, 1, 1] == 4
  # Still the slow cell in the slow bin, the fast one in the fast bin.
  fast = quality(tensor, weights=speed_weights(tensor, 2, outside=w)[1])
  assert best_transition(slow, "trot", "jump").source_cell == 1
  assert best_transition(fast, "trot", "jump").source_cell == 3
  with pytest.raises(ValueError, match="weights must be finite"):
    quality(tensor, weights=-np.ones(tensor.shape))
  with pytest.raises(ValueError, match="weights must be finite"):
    quality(tensor, weights=np.ones(tensor.shape[:-1]))
  with pytest.raises(ValueError, match="outside is the weight"):
    speed_weights(tensor, 2, outside=1.5)
