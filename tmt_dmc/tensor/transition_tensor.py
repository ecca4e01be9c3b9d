"""`TransitionTensor`: the raw outcomes of switching controllers, T[m, φ, n, ω] = (η, Δt, e, α).

For every ordered pair of distinct motions (m, n) of a vocabulary, every source phase
φ_i = i / P and every destination phase ω_j = j / Q, the tensor holds R repeated samples
of the outcome of switching from the template of m (at phase φ_i of its cycle) to the
template of n (started at phase ω_j of its reference). Arrays, shape (M, P, M, Q, R):

  alive     bool   η: the character is still up after the transition.
  diverged  bool   the physics blew up; such a sample is invalid, in no statistic.
  duration  float  Δt, seconds from the switch until the destination is stable; NaN when
                   not alive, or alive but never stabilized.
  effort    float  e, the transition's summed joint torque over the destination's mean
                   effort per stable cycle (so > 0; 1 is "as hard as one plain cycle").
  accuracy  float  α as stored: the *mean* control reward over the destination's first
                   stable cycle (>= 0). The paper's α is their sum; the window is fixed
                   per destination (metadata "accuracy", `quality.accuracy_window_steps`),
                   so `quality(alpha="sum")` recovers the sum as the mean times it.
  filled    bool   the sample has been simulated.

Optional (None in tensors built before it was recorded):

  speed     float  the destination's forward-speed directive of the sample, m/s (NaN
                   where not filled), for queries at the speed asked (`quality`'s
                   `sample_mask`, `UnifiedOptions(speed_bins=...)`).

Diagonal entries (m == n) are unused and never filled. `metadata` is a free-form,
JSON-serializable dict (template hashes, seed, code version, β, δ, ...).
"""

import hashlib

import numpy as np

from tmt_dmc.motions.motion import check_phase

# Outcome arrays and their dtypes, in storage order.
FIELDS = {
  "alive": np.bool_,
  "diverged": np.bool_,
  "duration": np.float64,
  "effort": np.float64,
  "accuracy": np.float64,
  "filled": np.bool_,
}
# The metadata key under which population records each motion's template content hash
# (a dict motion -> hash), checked by `storage.load(expected_templates=...)`.
TEMPLATE_HASHES = "templates"


def _positive_int(value, name):
  if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
    raise ValueError(f"{name} must be a positive integer; got {value!r}")
  return int(value)


def _check_vocabulary(vocabulary):
  if isinstance(vocabulary, str):
    raise ValueError(
      f"vocabulary must be a sequence of motion names, not the string {vocabulary!r}"
    )
  try:
    names = tuple(vocabulary)
  except TypeError as error:
    raise ValueError(
      f"vocabulary must be a sequence of motion names; got {vocabulary!r}"
    ) from error
  if len(names) < 2:
    raise ValueError(f"vocabulary needs at least 2 motions to transition between; got {names}")
  if not all(isinstance(name, str) and name for name in names):
    raise ValueError(f"vocabulary must hold non-empty strings; got {names}")
  if len(set(names)) != len(names):
    duplicates = sorted({name for name in names if names.count(name) > 1})
    raise ValueError(f"vocabulary has duplicate motions {duplicates}: {names}")
  return names


def check_outcomes(alive, diverged, duration, effort, accuracy, where="outcomes"):
  """Raises ValueError unless the valid samples' outcomes are in range.

  Only valid (non-diverged) samples are checked, and of those only what a statistic
  reads: an alive sample's duration is NaN (never stabilized) or finite and >= 0; an
  alive, stabilized sample has a finite effort > 0 and a finite accuracy >= 0.
  """
  stable = alive & ~diverged & ~np.isnan(duration)
  bad = stable & ~(np.isfinite(duration) & (duration >= 0.0))
  if np.any(bad):
    raise ValueError(
      f"{where}: duration must be NaN (never stabilized) or a finite number of seconds >= 0 "
      f"for alive samples; got {np.unique(duration[bad])[:5]}"
    )
  bad = stable & ~(np.isfinite(effort) & (effort > 0.0))
  if np.any(bad):
    raise ValueError(
      f"{where}: effort must be finite and > 0 (normalized by the destination's mean effort per "
      f"cycle) for alive, stabilized samples; got {np.unique(effort[bad])[:5]}"
    )
  bad = stable & ~(np.isfinite(accuracy) & (accuracy >= 0.0))
  if np.any(bad):
    raise ValueError(
      f"{where}: accuracy must be finite and >= 0 (control rewards over the first stable "
      "cycle) for alive, "
      f"stabilized samples; got {np.unique(accuracy[bad])[:5]}"
    )


class TransitionTensor:
  """The raw transition outcomes of a vocabulary, T[m, φ, n, ω] = (η, Δt, e, α), R per cell.

  Attributes:
    vocabulary: tuple of motion names; its order is the order of the m and n axes.
    source_cells, destination_cells, repetitions: P, Q and R.
    alive, diverged, duration, effort, accuracy, filled: the (M, P, M, Q, R) arrays (see
      the module docstring).
    speed: the optional (M, P, M, Q, R) destination speeds, or None.
    metadata: a JSON-serializable dict.
  """

  def __init__(
    self,
    vocabulary,
    alive,
    diverged,
    duration,
    effort,
    accuracy,
    filled,
    metadata=None,
    speed=None,
  ):
    """A tensor from full arrays (see `empty` for a fresh one), validated.

    Raises:
      ValueError: naming what was expected, for a bad vocabulary, array shape, dtype,
        filled diagonal entry or out-of-range outcome.
    """
    self.vocabulary = _check_vocabulary(vocabulary)
    arrays = dict(
      alive=alive,
      diverged=diverged,
      duration=duration,
      effort=effort,
      accuracy=accuracy,
      filled=filled,
    )
    first = np.asarray(alive)
    if first.ndim != 5:
      raise ValueError(f"alive must have shape (M, P, M, Q, R); got {first.shape}")
    count = len(self.vocabulary)
    shape = (count, first.shape[1], count, first.shape[3], first.shape[4])
    if first.shape != shape or 0 in shape:
      raise ValueError(
        f"arrays must have shape (M, P, M, Q, R) with M = {count} motions and P, Q, R >= 1; "
        f"got alive {first.shape}"
      )
    for name, dtype in FIELDS.items():
      value = np.asarray(arrays[name])
      if value.shape != shape:
        raise ValueError(f"{name} must have shape {shape} like alive; got {value.shape}")
      if dtype is np.bool_ and value.dtype != np.bool_:
        raise ValueError(f"{name} must be a bool array; got dtype {value.dtype}")
      if dtype is np.float64 and not np.issubdtype(value.dtype, np.floating):
        raise ValueError(f"{name} must be a float array; got dtype {value.dtype}")
      setattr(self, name, np.array(value, dtype=dtype))
    diagonal = np.arange(count)
    if np.any(self.filled[diagonal, :, diagonal]):
      raise ValueError("diagonal entries (source == destination) must never be filled")
    filled = self.filled
    check_outcomes(
      self.alive[filled],
      self.diverged[filled],
      self.duration[filled],
      self.effort[filled],
      self.accuracy[filled],
    )
    self.speed = None
    if speed is not None:
      speed = np.asarray(speed)
      if speed.shape != shape or not np.issubdtype(speed.dtype, np.floating):
        raise ValueError(
          f"speed must be a float array of shape {shape}; got {speed.dtype} {speed.shape}"
        )
      self.speed = np.array(speed, dtype=np.float64)
    if metadata is None:
      metadata = {}
    if not isinstance(metadata, dict):
      raise ValueError(f"metadata must be a dict; got {type(metadata).__name__}")
    self.metadata = dict(metadata)

  @classmethod
  def empty(cls, vocabulary, source_cells, destination_cells, repetitions, metadata=None):
    """A tensor with nothing filled: P = `source_cells`, Q = `destination_cells`, R = `repetitions`."""
    vocabulary = _check_vocabulary(vocabulary)
    count = len(vocabulary)
    shape = (
      count,
      _positive_int(source_cells, "source_cells"),
      count,
      _positive_int(destination_cells, "destination_cells"),
      _positive_int(repetitions, "repetitions"),
    )
    falses = np.zeros(shape, dtype=bool)
    nans = np.full(shape, np.nan)
    return cls(vocabulary, falses, falses, nans, nans, nans, falses, metadata)

  def __repr__(self):
    return (
      f"TransitionTensor(vocabulary={self.vocabulary}, source_cells={self.source_cells}, "
      f"destination_cells={self.destination_cells}, repetitions={self.repetitions}, "
      f"filled={self.fill_fraction():.1%})"
    )

  @property
  def shape(self):
    """(M, P, M, Q, R)."""
    return self.alive.shape

  @property
  def source_cells(self):
    return self.shape[1]

  @property
  def destination_cells(self):
    return self.shape[3]

  @property
  def repetitions(self):
    return self.shape[4]

  @property
  def source_phases(self):
    """φ_i = i / P, the source phase of each source cell."""
    return np.arange(self.source_cells) / self.source_cells

  @property
  def destination_phases(self):
    """ω_j = j / Q, the destination phase of each destination cell."""
    return np.arange(self.destination_cells) / self.destination_cells

  @property
  def valid(self):
    """Samples that count in statistics: filled and not diverged, (M, P, M, Q, R)."""
    return self.filled & ~self.diverged

  def index(self, motion):
    """The axis index of `motion` (a name of the vocabulary, or an index into it)."""
    return _index(self.vocabulary, motion)

  def source_cell(self, phase):
    """The source cell nearest each phase in [0, 1) (cyclic: 0.99 with P = 24 is cell 0)."""
    return _nearest_cell(phase, self.source_cells)

  def destination_cell(self, phase):
    """The destination cell nearest each phase in [0, 1) (cyclic)."""
    return _nearest_cell(phase, self.destination_cells)

  def pairs(self):
    """The ordered pairs of distinct motions (source, destination), in vocabulary order."""
    return [(m, n) for m in self.vocabulary for n in self.vocabulary if m != n]

  def fingerprint(self):
    """A short hash of the outcome arrays: which tensor a verification (`tensor.resampling`) is of."""
    digest = hashlib.sha256()
    for name in FIELDS:
      digest.update(np.ascontiguousarray(getattr(self, name)).tobytes())
    if self.speed is not None:
      digest.update(np.ascontiguousarray(self.speed).tobytes())
    return digest.hexdigest()[:16]

  def copy(self):
    return TransitionTensor(
      self.vocabulary,
      self.alive,
      self.diverged,
      self.duration,
      self.effort,
      self.accuracy,
      self.filled,
      dict(self.metadata),
      speed=self.speed,
    )

  def set_samples(
    self,
    m,
    n,
    source_cell_idx,
    destination_cell_idx,
    repetition_idx,
    *,
    alive,
    duration,
    effort,
    accuracy,
    diverged=False,
    speed=None,
  ):
    """Records simulated samples and marks them filled (vectorized; overwrites).

    speed: the samples' destination speed directives (optional; recorded in `speed`).

    The indices broadcast together (m and n: motion names or indices, scalars or arrays;
    the rest: cell and repetition indices), and the outcomes broadcast to their shape.

    Raises:
      ValueError: for an unknown motion, m == n, an index out of range, the same sample
        twice in one call, or an out-of-range outcome (see `check_outcomes`).
    """
    m_idx = self._motion_indices(m, "m")
    n_idx = self._motion_indices(n, "n")
    i_idx = _cell_indices(source_cell_idx, self.source_cells, "source_cell_idx")
    j_idx = _cell_indices(destination_cell_idx, self.destination_cells, "destination_cell_idx")
    r_idx = _cell_indices(repetition_idx, self.repetitions, "repetition_idx")
    try:
      m_idx, i_idx, n_idx, j_idx, r_idx = np.broadcast_arrays(m_idx, i_idx, n_idx, j_idx, r_idx)
    except ValueError as error:
      raise ValueError(f"sample indices must broadcast together ({error})") from error
    if np.any(m_idx == n_idx):
      same = sorted({self.vocabulary[k] for k in m_idx[m_idx == n_idx].ravel()})
      raise ValueError(f"source and destination must differ (the diagonal is unused); got {same}")
    index = (m_idx, i_idx, n_idx, j_idx, r_idx)
    flat = np.ravel_multi_index(index, self.shape).ravel()
    if len(np.unique(flat)) != len(flat):
      raise ValueError("set_samples got the same sample more than once in one call")
    values = {}
    for name, value in (
      ("alive", alive),
      ("diverged", diverged),
      ("duration", duration),
      ("effort", effort),
      ("accuracy", accuracy),
    ):
      dtype = FIELDS[name]
      array = np.asarray(value)
      if dtype is np.bool_ and array.dtype != np.bool_:
        if not np.all(np.isin(array, (0, 1))):
          raise ValueError(f"{name} must be bool (or 0/1); got {np.unique(array)[:5]}")
      try:
        values[name] = np.broadcast_to(array.astype(dtype), m_idx.shape)
      except ValueError as error:
        raise ValueError(
          f"{name} must broadcast to the indices' shape {m_idx.shape}; got shape {array.shape}"
        ) from error
    check_outcomes(**values, where="set_samples")
    for name, value in values.items():
      getattr(self, name)[index] = value
    if speed is not None:
      if self.speed is None:
        self.speed = np.full(self.shape, np.nan)
      self.speed[index] = np.broadcast_to(np.asarray(speed, dtype=np.float64), m_idx.shape)
    self.filled[index] = True

  def is_complete(self):
    """Whether every off-diagonal sample has been simulated."""
    return self.fill_fraction() == 1.0

  def fill_fraction(self):
    """The fraction of off-diagonal samples simulated, in [0, 1]."""
    count = len(self.vocabulary)
    used = self.filled.sum() - self.filled[np.arange(count), :, np.arange(count)].sum()
    total = count * (count - 1) * self.source_cells * self.destination_cells * self.repetitions
    return float(used / total)

  def unfilled(self):
    """Index arrays (m, i, n, j, r) of the off-diagonal samples still to simulate."""
    todo = ~self.filled
    count = len(self.vocabulary)
    todo[np.arange(count), :, np.arange(count)] = False
    return np.nonzero(todo)

  def _motion_indices(self, motion, name):
    if isinstance(motion, str | int | np.integer):
      return np.asarray(self.index(motion))
    values = np.asarray(motion)
    if values.ndim == 0:
      return np.asarray(self.index(values[()]))
    if np.issubdtype(values.dtype, np.integer):
      bad = (values < 0) | (values >= len(self.vocabulary))
      if np.any(bad):
        raise ValueError(
          f"{name}: motion indices must be in [0, {len(self.vocabulary)}) for "
          f"{list(self.vocabulary)}; got {np.unique(values[bad])[:5]}"
        )
      return values.astype(np.intp)
    # Object dtype keeps a mixed list's ints ints (asarray would make them strings).
    values = np.asarray(motion, dtype=object)
    try:
      indices = [self.index(value) for value in values.ravel()]
      return np.array(indices, dtype=np.intp).reshape(values.shape)
    except ValueError as error:
      raise ValueError(f"{name}: {error}") from error


def _index(vocabulary, motion):
  """The index of `motion` (a name or an index) in `vocabulary`, or a ValueError listing them."""
  if isinstance(motion, str | np.str_):
    if motion in vocabulary:
      return vocabulary.index(str(motion))
    raise ValueError(
      f"unknown motion {str(motion)!r}; the tensor's vocabulary is {list(vocabulary)}"
    )
  if isinstance(motion, int | np.integer) and not isinstance(motion, bool):
    if 0 <= motion < len(vocabulary):
      return int(motion)
    raise ValueError(
      f"motion index {motion} out of range for {len(vocabulary)} motions {list(vocabulary)}"
    )
  raise ValueError(f"a motion is a name of {list(vocabulary)} or an index; got {motion!r}")


def _nearest_cell(phase, count):
  cells = np.rint(check_phase(phase) * count).astype(np.intp) % count
  return int(cells) if cells.ndim == 0 else cells


def _cell_indices(value, count, name):
  array = np.asarray(value)
  if array.dtype == np.bool_ or not np.issubdtype(array.dtype, np.integer):
    raise ValueError(f"{name} must be integer indices in [0, {count}); got dtype {array.dtype}")
  if np.any((array < 0) | (array >= count)):
    bad = np.unique(array[(array < 0) | (array >= count)])[:5]
    raise ValueError(f"{name} must be in [0, {count}); got {bad}")
  return array.astype(np.intp)
