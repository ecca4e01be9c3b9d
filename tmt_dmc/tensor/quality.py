"""Transition quality from the raw outcomes, as in the paper's "Unifying Controllers".

Per sample w = (m, φ, n, ω), the consolidated outcome (generalized with preference
weights; w = (1, 1, 1) is the paper's Γ_w = η · α / e · exp(−Δt)):

  Γ = η · α^w_accuracy / e^w_effort · exp(−w_duration · Δt)          (Δt in seconds)

Γ is 0 where the character fell, and also where it survived but the destination never
stabilized (Δt = NaN reads as an infinite duration). A cell's Γ is the mean over its
valid (filled, non-diverged) repetitions.

α, the control accuracy, is the mean of the control rewards over the destination's first
stable cycle by default (`alpha="mean"`, what the tensor stores per sample); the paper's,
and the original release's `np.sum(control_reward[cycles[0]:cycles[1]])`, is their sum
(`alpha="sum"`). The window's length in steps is fixed per destination
(`accuracy_window_steps`), so the sum is the stored mean times it, without repopulating. For
a pair the two differ by one factor L_n, so Γ scales by L_n and ζ by L_n²: with β fixed,
the choice moves the argmax through ψ alone. The sum measured worse on the development seed
0 (`benchmarks/results/tensor/alpha_seed0.json`), so the mean is the default.

The neighbourhood of a cell is the 2-D sub-tensor {m, φ ± δ, n, ω ± δ}: (2k + 1) × (2k + 1)
cells, wrapping around in both phase axes since phases are cyclic. Over all valid
samples (all repetitions) of the neighbourhood, η_w(δ) is the fraction alive and ζ_w(δ)
the (population) variance of Γ (`variance_over="valid"`; with `"alive"`, over the alive
samples only, as the original release, where a fallen sample's Γ is NaN); the stability
and the quality are

  ψ_w(δ) = η_w(δ) · exp(−β ζ_w(δ)),   β = 0.015,
  Q_w = ψ_w(δ) · Γ_w.

Beyond the paper, the cautious quality Q̃_w = ψ_w(δ) · min(Γ_w, Γ̄_w(δ)) trusts a cell's Γ no
further than the mean Γ̄_w(δ) of its neighbourhood. A cell's Γ is a mean of a few
repetitions, so the argmax of Q over many fine cells picks the luckiest of them: with
24×24 cells of 4 repetitions, cells whose four samples all survived and stabilized at
once where twelve more samples say 0.67-0.83 (`experiments.selection_truth`). The minimum
keeps the cell's own evidence too: at 12×12 cells, where neighbours differ for real,
the neighbourhood's mean alone picked cells whose own samples fell. It is no general cure:
on all six motions it ties Q at 24×24 (27 of 30 pairs >= 0.95; the pairs out of sit mended,
stand→jump broken) and loses at 12×12 (26 against 27), so Q stays the default
(`benchmarks/results/tensor_selection/`).

Also beyond the paper, the verified quality takes the other way out of the winner's curse:
fresh samples. Given a verification (`tensor.resampling.verify`: each pair's best cells
simulated again with another seed), a verified cell's quality is ψ_w(δ) · Γ_v, with Γ_v the
mean Γ over its fresh samples alone, and every other cell keeps Q_w.

`quality` computes every table at once with cyclic window sums (cumulative sums over a
circularly padded axis) of per-cell counts, Σ Γ and Σ Γ²; `quality_reference` is the
same by plain loops, for the tests and the benchmark only.
"""

import dataclasses
import math

import numpy as np

from tmt_dmc.tensor.transition_tensor import _index

BETA = 0.015
SELECTIONS = ("quality", "outcome", "stability", "cautious", "verified")
# α: the sum of the control rewards over the destination's first stable cycle (the paper's
# and the original release's), or their mean (what the tensor stores per sample; the default,
# chosen on seed 0: `benchmarks/results/tensor/alpha_seed0.json`).
ALPHAS = ("sum", "mean")
DEFAULT_ALPHA = "mean"
# ζ over the neighbourhood's valid samples (the project's) or its alive ones (the release's).
VARIANCE_OVER = ("valid", "alive")
# The tensor metadata key that says what its `accuracy` array holds: {"stored": "mean" or
# "sum", "window_steps": {motion: steps of its first stable cycle}} (`population` writes it).
ACCURACY_KEY = "accuracy"


@dataclasses.dataclass(frozen=True)
class Preferences:
  """User preference weights of the consolidated outcome (exponents; all >= 0).

  Γ = η · α^accuracy / e^effort · exp(−duration · Δt); (1, 1, 1) is the paper's, and a
  weight of 0 ignores that outcome.
  """

  duration: float = 1.0
  effort: float = 1.0
  accuracy: float = 1.0

  def __post_init__(self):
    for field in dataclasses.fields(self):
      value = getattr(self, field.name)
      try:
        value = float(value)
      except (TypeError, ValueError) as error:
        raise ValueError(f"preference {field.name} must be a number >= 0; got {value!r}") from error
      if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"preference {field.name} must be finite and >= 0; got {value}")
      object.__setattr__(self, field.name, value)


@dataclasses.dataclass(frozen=True)
class QualityTables:
  """Per-cell tables, each (M, P, M, Q); the diagonal (m == n) is all zeros (NaN for means).

  Attributes:
    vocabulary, source_cells, destination_cells: the tensor's.
    preferences, beta: what the tables were computed with (and alpha, variance_over below).
    radius: (k along φ, k along ω), the neighbourhood's half-width in cells.
    samples: valid (filled, non-diverged) samples per cell.
    consolidated: Γ, the mean over the cell's valid samples (0 where none).
    cell_alive_fraction: the fraction of the cell's valid samples alive (0 where none).
    duration, effort, accuracy: means over the cell's alive, stabilized valid samples
      (NaN where none); accuracy is α as `alpha` defines it.
    alive_fraction: η_w(δ), the fraction alive over the neighbourhood's valid samples.
    variance: ζ_w(δ), the variance of Γ over the neighbourhood's valid samples (alive ones
      with variance_over="alive").
    stability: ψ_w(δ) = η_w(δ) · exp(−β ζ_w(δ)); 0 where the cell has no valid sample.
    quality: Q_w = ψ_w(δ) · Γ_w.
    neighbourhood_consolidated: Γ̄_w(δ), Γ's mean over the neighbourhood's valid samples.
    cautious_quality: Q̃_w = ψ_w(δ) · min(Γ_w, Γ̄_w(δ)) (beyond the paper; see the module
      docstring).
    verified: cells whose fresh samples the verification holds (all False without one).
    verified_consolidated: Γ_v, Γ's mean over a verified cell's fresh samples (NaN elsewhere).
    verified_quality: ψ_w(δ) · Γ_v on verified cells, Q_w elsewhere.
    alpha, variance_over: the definitions of α and ζ the tables were computed with.
  """

  vocabulary: tuple
  source_cells: int
  destination_cells: int
  preferences: Preferences
  beta: float
  radius: tuple
  samples: np.ndarray
  consolidated: np.ndarray
  cell_alive_fraction: np.ndarray
  duration: np.ndarray
  effort: np.ndarray
  accuracy: np.ndarray
  alive_fraction: np.ndarray
  variance: np.ndarray
  stability: np.ndarray
  quality: np.ndarray
  neighbourhood_consolidated: np.ndarray
  cautious_quality: np.ndarray
  verified: np.ndarray = None
  verified_consolidated: np.ndarray = None
  verified_quality: np.ndarray = None
  alpha: str = "mean"
  variance_over: str = "valid"

  def __post_init__(self):
    # Tables made without a verification: nothing verified, the verified quality is Q.
    if self.verified is None:
      object.__setattr__(self, "verified", np.zeros(self.quality.shape, dtype=bool))
    if self.verified_consolidated is None:
      object.__setattr__(self, "verified_consolidated", np.full(self.quality.shape, np.nan))
    if self.verified_quality is None:
      object.__setattr__(self, "verified_quality", self.quality)

  @property
  def source_phases(self):
    return np.arange(self.source_cells) / self.source_cells

  @property
  def destination_phases(self):
    return np.arange(self.destination_cells) / self.destination_cells

  def index(self, motion):
    return _index(self.vocabulary, motion)

  def table(self, selection="quality"):
    """The table a selection maximizes: "quality" (Q), "outcome" (Γ), "stability" (ψ),
    "cautious" (Q̃) or "verified" (ψ · Γ_v where verified, else Q)."""
    if selection == "quality":
      return self.quality
    if selection == "verified":
      if not self.verified.any():
        raise ValueError(
          'selection "verified" needs tables computed with a verification '
          "(quality(tensor, verification=...)); make one with python -m tmt_dmc.tensor.verify "
          f"--vocab={','.join(self.vocabulary)}"
        )
      return self.verified_quality
    if selection == "cautious":
      return self.cautious_quality
    if selection == "outcome":
      return self.consolidated
    if selection == "stability":
      return self.stability
    raise ValueError(f"selection must be one of {SELECTIONS}; got {selection!r}")


def _preferences(preferences):
  if preferences is None:
    return Preferences()
  if isinstance(preferences, Preferences):
    return preferences
  if isinstance(preferences, dict):
    unknown = sorted(set(preferences) - {"duration", "effort", "accuracy"})
    if unknown:
      raise ValueError(f"unknown preferences {unknown}; expected duration, effort, accuracy")
    return Preferences(**preferences)
  raise ValueError(f"preferences must be a Preferences or a dict; got {preferences!r}")


def _beta(beta):
  beta = float(beta)
  if not (math.isfinite(beta) and beta >= 0.0):
    raise ValueError(f"beta must be finite and >= 0; got {beta}")
  return beta


def neighbourhood_radius(delta, cells):
  """k = max(1, round(δ · cells)) cells either side; δ = None is one cell.

  Capped at (cells − 1) // 2 so that the cyclic window never counts a cell twice.
  """
  if delta is None:
    radius = 1
  else:
    delta = float(delta)
    if not (math.isfinite(delta) and 0.0 <= delta < 1.0):
      raise ValueError(f"delta is a phase fraction in [0, 1); got {delta}")
    radius = max(1, round(delta * cells))
  return min(radius, (cells - 1) // 2)


def _alpha(alpha):
  if alpha not in ALPHAS:
    raise ValueError(f"alpha must be one of {ALPHAS} (over the first stable cycle); got {alpha!r}")
  return alpha


def _variance_over(variance_over):
  if variance_over not in VARIANCE_OVER:
    raise ValueError(
      f"variance_over must be one of {VARIANCE_OVER} (ζ over the neighbourhood's valid or "
      f"alive samples); got {variance_over!r}"
    )
  return variance_over


def accuracy_window_steps(tensor):
  """(M,) control steps of each destination's first stable cycle, the window of α.

  Read from the tensor's metadata (`ACCURACY_KEY`) where population recorded it, else from
  the registered motions as population computes it (`transitions.stable_window_steps` of
  the motion's period at the control timestep): a tensor's templates are hash-checked on
  loading, and with them the motions' periods.
  """
  recorded = (tensor.metadata.get(ACCURACY_KEY) or {}).get("window_steps")
  if recorded is not None:
    missing = [name for name in tensor.vocabulary if name not in recorded]
    if missing:
      raise ValueError(f"the tensor's metadata gives no accuracy window for {missing}")
    return np.array([int(recorded[name]) for name in tensor.vocabulary], dtype=np.int64)
  from tmt_dmc import motions
  from tmt_dmc.sim.env import CONTROL_TIMESTEP
  from tmt_dmc.tensor.transitions import stable_window_steps

  periods = [motions.get(name).period for name in tensor.vocabulary]
  return np.asarray(stable_window_steps(periods, CONTROL_TIMESTEP), dtype=np.int64)


def accuracy_samples(tensor, alpha=DEFAULT_ALPHA):
  """α per sample, (M, P, M, Q, R), as `alpha` defines it ("sum" or "mean" of the control
  rewards over the first stable cycle), from what the tensor stores (its metadata says
  which; a tensor that does not say stores the mean)."""
  alpha = _alpha(alpha)
  stored = (tensor.metadata.get(ACCURACY_KEY) or {}).get("stored", "mean")
  if stored not in ALPHAS:
    raise ValueError(f"the tensor's metadata says its accuracy is the {stored!r}, not {ALPHAS}")
  if alpha == stored:
    return tensor.accuracy
  steps = accuracy_window_steps(tensor)[None, None, :, None, None].astype(np.float64)
  return tensor.accuracy * steps if alpha == "sum" else tensor.accuracy / steps


def consolidated_samples(tensor, preferences=None, alpha=DEFAULT_ALPHA):
  """Γ per sample, (M, P, M, Q, R): NaN where invalid, 0 where fallen or never stabilized;
  α as `alpha` defines it (`accuracy_samples`)."""
  preferences = _preferences(preferences)
  valid = tensor.valid
  stable = valid & tensor.alive & np.isfinite(tensor.duration)
  accuracy = accuracy_samples(tensor, alpha)
  gamma = np.where(valid, 0.0, np.nan)
  with np.errstate(over="ignore"):
    gamma[stable] = (
      accuracy[stable] ** preferences.accuracy
      / tensor.effort[stable] ** preferences.effort
      * np.exp(-preferences.duration * tensor.duration[stable])
    )
  return gamma


def _cyclic_window_sum(values, axis, radius):
  """Σ over offsets −radius..radius along `axis`, wrapping around (values[(i + d) mod n])."""
  if radius == 0:
    return values.copy()
  count = values.shape[axis]
  head = np.take(values, np.arange(count - radius, count), axis=axis)
  tail = np.take(values, np.arange(radius), axis=axis)
  padded = np.concatenate([head, values, tail], axis=axis)
  zero = np.zeros_like(np.take(padded, [0], axis=axis))
  running = np.concatenate([zero, np.cumsum(padded, axis=axis)], axis=axis)
  width = 2 * radius + 1
  upper = np.take(running, np.arange(width, width + count), axis=axis)
  lower = np.take(running, np.arange(count), axis=axis)
  return upper - lower


def _ratio(numerator, denominator, empty):
  """numerator / denominator, `empty` where the denominator is 0."""
  out = np.full(np.broadcast(numerator, denominator).shape, empty, dtype=np.float64)
  np.divide(numerator, denominator, out=out, where=denominator > 0)
  return out


def check_verification(tensor, verification):
  """Raises ValueError unless `verification` was made for `tensor` (same grid and outcomes)."""
  from tmt_dmc.tensor.transition_tensor import TransitionTensor

  command = f"python -m tmt_dmc.tensor.verify --vocab={','.join(tensor.vocabulary)}"
  if not isinstance(verification, TransitionTensor):
    raise ValueError(f"a verification is a TransitionTensor; got {type(verification).__name__}")
  if verification.vocabulary != tensor.vocabulary or verification.shape[:4] != tensor.shape[:4]:
    raise ValueError(
      f"the verification covers {list(verification.vocabulary)} on a "
      f"{verification.source_cells}×{verification.destination_cells} grid, the tensor "
      f"{list(tensor.vocabulary)} on {tensor.source_cells}×{tensor.destination_cells}: "
      f"rerun {command}"
    )
  made_for = verification.metadata.get("verifies")
  if made_for != tensor.fingerprint():
    raise ValueError(
      f"the verification was made for the tensor of fingerprint {made_for}, not for this one "
      f"({tensor.fingerprint()}): the tensor was rebuilt or changed since; rerun {command} "
      "--noresume"
    )


def _verified(tensor, verification, preferences, stability, quality_table, alpha):
  """(verified, Γ_v, verified quality) of a checked verification."""
  check_verification(tensor, verification)
  gamma = consolidated_samples(verification, preferences, alpha)
  verified = verification.filled.all(axis=-1)
  count = verification.valid.sum(axis=-1)
  mean = _ratio(np.where(verification.valid, gamma, 0.0).sum(axis=-1), count, 0.0)
  consolidated = np.where(verified, mean, np.nan)
  return verified, consolidated, np.where(verified, stability * mean, quality_table)


def restrict(tensor, sample_mask):
  """A copy of `tensor` whose samples outside `sample_mask` ((M, P, M, Q, R) bool) are unfilled."""
  mask = np.asarray(sample_mask)
  if mask.shape != tensor.shape or mask.dtype != np.bool_:
    raise ValueError(
      f"sample_mask must be a bool array of shape {tensor.shape}; got {mask.dtype} {mask.shape}"
    )
  restricted = tensor.copy()
  restricted.filled &= mask
  return restricted


def speed_bin(speed, motion, bins):
  """Which of `bins` equal parts of `motion`'s forward-speed directive range `speed` lies
  in (clipped to the ends; NaN where `speed` is NaN); None for a motion without a range."""
  from tmt_dmc.sim.env import directive_range

  low, high = directive_range(motion)
  if high[0] <= low[0]:
    return None
  return np.clip(np.floor((np.asarray(speed) - low[0]) / (high[0] - low[0]) * bins), 0, bins - 1)


def speed_bin_masks(tensor, bins, reach=0):
  """Per bin b of `bins` equal parts of each destination's speed range, the (M, P, M, Q, R)
  mask of the samples whose destination speed lies in it, or within `reach` bins of it
  (more samples per table, a coarser speed). A destination without a speed range (stand,
  sit), or a sample without a recorded speed, counts in every bin.

  Raises:
    ValueError: if the tensor records no speeds (built before they were recorded).
  """
  from tmt_dmc import motions

  if tensor.speed is None:
    raise ValueError(
      "this tensor records no destination speeds (built before they were); rebuild it with "
      f"python -m tmt_dmc.tensor.build --vocab={','.join(tensor.vocabulary)} --noresume"
    )
  masks = np.zeros((bins,) + tensor.shape, dtype=bool)
  for n, name in enumerate(tensor.vocabulary):
    speed = tensor.speed[:, :, n]
    index = speed_bin(speed, motions.get(name), bins)
    if index is None:
      masks[:, :, :, n] = True
      continue
    for b in range(bins):
      # A sample without a recorded speed (NaN) says nothing of it: it counts in every bin.
      masks[b, :, :, n] = (np.abs(index - b) <= reach) | np.isnan(speed)
  return masks


def speed_weights(tensor, bins, outside=0.0, reach=0):
  """Per bin b of `bins`, (M, P, M, Q, R) sample weights for `quality(weights=...)`: 1 for
  the samples of `speed_bin_masks(tensor, bins, reach)[b]`, `outside` for the others.

  outside = 0 keeps a bin's own samples alone (as `restrict` does); 1 weighs every sample
  alike (the paper's Q for every bin); between them each bin's table leans on its own
  speeds without dropping the rest of the range's samples, whose numbers it needs against
  the winner's curse.
  """
  if not 0.0 <= outside <= 1.0:
    raise ValueError(f"outside is the weight of the other bins' samples, in [0, 1]; got {outside}")
  return np.where(speed_bin_masks(tensor, bins, reach=reach), 1.0, float(outside))


def _sample_weights(tensor, weights):
  """(weight, valid): each sample's weight (0 where invalid) and where it counts."""
  valid = tensor.valid
  if weights is None:
    return valid.astype(np.float64), valid
  weight = np.asarray(weights, dtype=np.float64)
  if weight.shape != tensor.shape or not np.all(np.isfinite(weight) & (weight >= 0.0)):
    raise ValueError(
      f"weights must be finite, >= 0 and of the tensor's shape {tensor.shape}; got "
      f"shape {weight.shape}"
    )
  weight = np.where(valid, weight, 0.0)
  return weight, weight > 0.0


def _cell_sums(tensor, gamma, weight, valid, accuracy):
  """Per-cell weighted sums of Γ (shifted by each pair's mean), alive counts and means
  (α's from `accuracy`, (M, P, M, Q, R)); Σ Γ and Σ Γ² also over the alive samples alone."""
  stable = valid & tensor.alive & np.isfinite(tensor.duration)
  outcomes = {"duration": tensor.duration, "effort": tensor.effort, "accuracy": accuracy}
  # Shift Γ by each pair's mean before squaring: E[x²] − E[x]² then loses little precision.
  with np.errstate(invalid="ignore"):
    counts = valid.sum(axis=(1, 3, 4))
    shift = _ratio(np.where(valid, gamma, 0.0).sum(axis=(1, 3, 4)), counts, 0.0)
    shift = shift[:, None, :, None, None]
  centred = np.where(valid, gamma - shift, 0.0)
  samples = weight.sum(axis=-1)
  alive = np.where(valid & tensor.alive, weight, 0.0).sum(axis=-1)
  stable_weight = np.where(stable, weight, 0.0)
  stable_count = stable_weight.sum(axis=-1)
  means = {
    name: _ratio((stable_weight * np.where(stable, values, 0.0)).sum(axis=-1), stable_count, np.nan)
    for name, values in outcomes.items()
  }
  alive_weight = np.where(valid & tensor.alive, weight, 0.0)
  return {
    "shift": shift,
    "samples": samples,
    "alive": alive,
    "total": (weight * centred).sum(axis=-1),
    "squares": (weight * centred**2).sum(axis=-1),
    "alive_total": (alive_weight * centred).sum(axis=-1),
    "alive_squares": (alive_weight * centred**2).sum(axis=-1),
    "consolidated": _ratio((weight * np.where(valid, gamma, 0.0)).sum(axis=-1), samples, 0.0),
    "cell_alive_fraction": _ratio(alive, samples, 0.0),
    "means": means,
  }


def _neighbourhood_variance(cells, window, near_samples, near_mean, variance_over):
  """ζ_w(δ): the variance of Γ (shifted) over the neighbourhood's valid samples, or over its
  alive ones alone (`variance_over="alive"`, the original release's)."""
  if variance_over == "alive":
    near_samples = window(cells["alive"])
    near_mean = _ratio(window(cells["alive_total"]), near_samples, 0.0)
    squares = window(cells["alive_squares"])
  else:
    squares = window(cells["squares"])
  return np.maximum(_ratio(squares, near_samples, 0.0) - near_mean**2, 0.0)


def _neighbourhood(cells, radius, beta, variance_over):
  """Per cell, over its neighbourhood of `radius` cells: the alive fraction η(δ), the
  variance ζ of Γ, the stability ψ and the mean Γ (shifted back; 0 where no samples)."""

  def window(values):
    return _cyclic_window_sum(_cyclic_window_sum(values, 1, radius[0]), 3, radius[1])

  samples, shift = cells["samples"], cells["shift"]
  near_samples = window(samples)
  near_mean = _ratio(window(cells["total"]), near_samples, 0.0)
  variance = _neighbourhood_variance(cells, window, near_samples, near_mean, variance_over)
  alive_fraction = _ratio(window(cells["alive"]), near_samples, 0.0)
  return {
    "alive": alive_fraction,
    "variance": variance,
    "stability": np.where(samples > 0, alive_fraction * np.exp(-beta * variance), 0.0),
    "consolidated": np.where(near_samples > 0, near_mean + shift[..., 0], 0.0),
  }


def quality(
  tensor,
  preferences=None,
  beta=BETA,
  delta=None,
  verification=None,
  weights=None,
  alpha=DEFAULT_ALPHA,
  variance_over="valid",
):
  """Every quality table of `tensor`, vectorized (see the module docstring).

  Args:
    tensor: a `TransitionTensor`.
    preferences: `Preferences` (or a dict of its fields); default (1, 1, 1), the paper's.
    beta: β of the stability, >= 0.
    delta: δ, the neighbourhood's half-width as a phase fraction; default one cell.
    verification: optional, the fresh samples of `tensor.resampling.verify` for this
      tensor (checked by its fingerprint).
    weights: optional (M, P, M, Q, R) weights >= 0 of the samples (beyond the paper, e.g.
      `speed_weights`): every mean, fraction and variance is then weighted by them, and a
      sample of weight 0 counts as absent. None: every sample weighs 1, the paper's.
    alpha: α as the "sum" or the "mean" of the control rewards over the first stable
      cycle (see the module docstring).
    variance_over: ζ over the neighbourhood's "valid" samples, or its "alive" ones only
      (the original release's).

  Returns:
    `QualityTables`.
  """
  preferences = _preferences(preferences)
  beta = _beta(beta)
  alpha, variance_over = _alpha(alpha), _variance_over(variance_over)
  radius = (
    neighbourhood_radius(delta, tensor.source_cells),
    neighbourhood_radius(delta, tensor.destination_cells),
  )
  gamma = consolidated_samples(tensor, preferences, alpha)
  weight, valid = _sample_weights(tensor, weights)
  cells = _cell_sums(tensor, gamma, weight, valid, accuracy_samples(tensor, alpha))

  consolidated = cells["consolidated"]
  near = _neighbourhood(cells, radius, beta, variance_over)
  alive_fraction, variance, stability = near["alive"], near["variance"], near["stability"]
  near_consolidated = near["consolidated"]
  means = cells["means"]
  verified = {}
  if verification is not None:
    tables = _verified(
      tensor, verification, preferences, stability, stability * consolidated, alpha
    )
    names = ("verified", "verified_consolidated", "verified_quality")
    verified = dict(zip(names, tables, strict=True))
  return QualityTables(
    vocabulary=tensor.vocabulary,
    source_cells=tensor.source_cells,
    destination_cells=tensor.destination_cells,
    preferences=preferences,
    beta=beta,
    radius=radius,
    samples=valid.sum(axis=-1).astype(np.int64),
    consolidated=consolidated,
    cell_alive_fraction=cells["cell_alive_fraction"],
    duration=means["duration"],
    effort=means["effort"],
    accuracy=means["accuracy"],
    alive_fraction=alive_fraction,
    variance=variance,
    stability=stability,
    quality=stability * consolidated,
    neighbourhood_consolidated=near_consolidated,
    cautious_quality=stability * np.minimum(consolidated, near_consolidated),
    **verified,
    alpha=alpha,
    variance_over=variance_over,
  )


def quality_reference(
  tensor,
  preferences=None,
  beta=BETA,
  delta=None,
  verification=None,
  alpha=DEFAULT_ALPHA,
  variance_over="valid",
):
  """`quality` by plain loops over cells, neighbours and repetitions: slow, obviously right.

  For the tests and the benchmark only (the original release filters its sample table
  once per sample, quadratic in the samples).
  """
  preferences = _preferences(preferences)
  beta = _beta(beta)
  alpha, variance_over = _alpha(alpha), _variance_over(variance_over)
  count, sources, _, destinations, _ = tensor.shape
  radius = (neighbourhood_radius(delta, sources), neighbourhood_radius(delta, destinations))
  lists = {
    name: getattr(tensor, name).tolist()
    for name in ("valid", "alive", "duration", "effort", "accuracy")
  }
  lists["accuracy"] = _reference_accuracy(tensor, lists["accuracy"], alpha)
  lists["variance_over"] = variance_over
  shape = (count, sources, count, destinations)
  tables = {
    name: np.zeros(shape)
    for name in (
      "consolidated",
      "cell_alive_fraction",
      "alive_fraction",
      "variance",
      "stability",
      "quality",
      "neighbourhood_consolidated",
      "cautious_quality",
    )
  }
  for name in ("duration", "effort", "accuracy"):
    tables[name] = np.full(shape, np.nan)
  samples = np.zeros(shape, dtype=np.int64)
  for m, i, n, j in np.ndindex(shape):
    if m != n:
      samples[m, i, n, j] = _reference_cell(
        lists, tensor.shape, (m, i, n, j), radius, preferences, beta, tables
      )
  if verification is not None:
    tables.update(
      _reference_verified(
        tensor, verification, preferences, tables["stability"], tables["quality"], alpha
      )
    )
  return QualityTables(
    vocabulary=tensor.vocabulary,
    source_cells=sources,
    destination_cells=destinations,
    preferences=preferences,
    beta=beta,
    radius=radius,
    samples=samples,
    **tables,
    alpha=alpha,
    variance_over=variance_over,
  )


def _reference_accuracy(tensor, accuracy, alpha):
  """The nested lists `accuracy` as α by `alpha`: each sample's stored value times (or over)
  its destination's window, one by one."""
  stored = (tensor.metadata.get(ACCURACY_KEY) or {}).get("stored", "mean")
  if alpha == stored:
    return accuracy
  steps = accuracy_window_steps(tensor).tolist()
  out = np.full(tensor.shape, np.nan).tolist()
  for m, i, n, j, r in np.ndindex(tensor.shape):
    value = accuracy[m][i][n][j][r]
    out[m][i][n][j][r] = value * steps[n] if alpha == "sum" else value / steps[n]
  return out


def _reference_outcome(lists, preferences, index):
  """Γ of one sample by the paper's formula, 0 for a fall or no settling."""
  m, i, n, j, r = index
  if not (lists["alive"][m][i][n][j][r] and math.isfinite(lists["duration"][m][i][n][j][r])):
    return 0.0
  return (
    math.pow(lists["accuracy"][m][i][n][j][r], preferences.accuracy)
    / math.pow(lists["effort"][m][i][n][j][r], preferences.effort)
    * math.exp(-preferences.duration * lists["duration"][m][i][n][j][r])
  )


def _reference_cell(lists, shape, cell_index, radius, preferences, beta, tables):
  """Fills one cell of `tables` by loops; returns its valid-sample count."""
  _, sources, _, destinations, repetitions = shape
  m, i, n, j = cell_index
  valid, alive, duration = lists["valid"], lists["alive"], lists["duration"]
  cell = [r for r in range(repetitions) if valid[m][i][n][j][r]]
  if cell:
    gammas = [_reference_outcome(lists, preferences, (m, i, n, j, r)) for r in cell]
    tables["consolidated"][m, i, n, j] = sum(gammas) / len(cell)
    tables["cell_alive_fraction"][m, i, n, j] = sum(alive[m][i][n][j][r] for r in cell) / len(cell)
  stable = [r for r in cell if alive[m][i][n][j][r] and math.isfinite(duration[m][i][n][j][r])]
  for name in ("duration", "effort", "accuracy"):
    if stable:
      values = lists[name]
      tables[name][m, i, n, j] = sum(values[m][i][n][j][r] for r in stable) / len(stable)
  neighbours = {
    ((i + di) % sources, (j + dj) % destinations)
    for di in range(-radius[0], radius[0] + 1)
    for dj in range(-radius[1], radius[1] + 1)
  }
  near_gammas, near_alive = [], []
  for ii, jj in sorted(neighbours):
    for r in range(repetitions):
      if valid[m][ii][n][jj][r]:
        near_gammas.append(_reference_outcome(lists, preferences, (m, ii, n, jj, r)))
        near_alive.append(alive[m][ii][n][jj][r])
  if not near_gammas:
    return len(cell)
  mean = sum(near_gammas) / len(near_gammas)
  spread = near_gammas
  if lists["variance_over"] == "alive":
    spread = [x for x, up in zip(near_gammas, near_alive, strict=True) if up]
  centre = sum(spread) / len(spread) if spread else 0.0
  variance = sum((x - centre) ** 2 for x in spread) / len(spread) if spread else 0.0
  alive_fraction = sum(near_alive) / len(near_alive)
  # An empty cell still has a neighbourhood, but no outcome to vouch for.
  stability = alive_fraction * math.exp(-beta * variance) if cell else 0.0
  tables["alive_fraction"][m, i, n, j] = alive_fraction
  tables["variance"][m, i, n, j] = variance
  tables["stability"][m, i, n, j] = stability
  tables["quality"][m, i, n, j] = stability * tables["consolidated"][m, i, n, j]
  tables["neighbourhood_consolidated"][m, i, n, j] = mean
  tables["cautious_quality"][m, i, n, j] = stability * min(tables["consolidated"][m, i, n, j], mean)
  return len(cell)


def _reference_verified(tensor, verification, preferences, stability, quality_table, alpha):
  """The verified tables of `quality_reference`, by loops over the fresh samples."""
  check_verification(tensor, verification)
  fresh = {
    field: getattr(verification, field).tolist()
    for field in ("valid", "alive", "duration", "effort", "accuracy", "filled")
  }
  fresh["accuracy"] = _reference_accuracy(verification, fresh["accuracy"], alpha)
  shape = stability.shape
  tables = {
    "verified": np.zeros(shape, dtype=bool),
    "verified_consolidated": np.full(shape, np.nan),
    "verified_quality": quality_table.copy(),
  }
  for m, i, n, j in np.ndindex(shape):
    if m == n or not all(fresh["filled"][m][i][n][j]):
      continue
    gammas = [
      _reference_outcome(fresh, preferences, (m, i, n, j, r))
      for r in range(verification.repetitions)
      if fresh["valid"][m][i][n][j][r]
    ]
    mean = sum(gammas) / len(gammas) if gammas else 0.0
    tables["verified"][m, i, n, j] = True
    tables["verified_consolidated"][m, i, n, j] = mean
    tables["verified_quality"][m, i, n, j] = stability[m, i, n, j] * mean
  return tables
