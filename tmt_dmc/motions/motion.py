"""`Motion`: one cycle of a reference motion, tabulated over phase and interpolated.

A motion is a cycle indexed by phase in [0, 1). It stores K samples (the `.npz` clip
format's arrays, see `tmt_dmc.motions.clip`) and answers queries at any phases, vectorized,
by periodic linear interpolation: cheap enough for training code that asks for thousands
of phases per step.

Frames: the *heading frame* is the world translated with the root's ground point (its x
and y) and turned with its yaw; z stays the height above the ground. Foot positions,
root linear and angular velocities are in it. Root orientations are wxyz quaternions of
the torso relative to the heading frame.
"""

import numpy as np

from tmt_dmc import characters


def field_shapes(character=characters.DEFAULT):
  """Per-sample trailing shapes of the tabulated arrays of `character`'s motions."""
  character = characters.get(character)
  joints, feet = character.num_joints, character.num_feet
  return {
    "joint_angles": (joints,),
    "joint_velocities": (joints,),
    "root_height": (),
    "root_orientation": (4,),
    "root_velocity": (3,),
    "root_angular_velocity": (3,),
    "foot_positions": (feet, 3),
    "foot_contacts": (feet,),
  }


# The tabulated arrays' names, K samples leading each (the quadruped's shapes, for reference).
FIELDS = field_shapes()


def check_phase(phase):
  """`phase` as a float64 array, or ValueError unless every value is finite and in [0, 1)."""
  try:
    values = np.asarray(phase, dtype=np.float64)
  except (TypeError, ValueError) as error:
    raise ValueError(
      f"phase must be a number or an array of numbers in [0, 1); got {phase!r}"
    ) from error
  bad = ~np.isfinite(values) | (values < 0.0) | (values >= 1.0)
  if np.any(bad):
    examples = np.unique(values[bad])[:5]
    raise ValueError(
      f"phase must be finite and in [0, 1) (0 inclusive, 1 exclusive); got {examples}"
    )
  return values


def validate_samples(samples, where, character=characters.DEFAULT):
  """Checks a dict of tabulated arrays; returns clean read-only float64/bool copies.

  Args:
    samples: a mapping with "phase" and every key of `FIELDS`.
    where: what the samples came from (a file name), for the error messages.
    character: the character whose joints and feet the arrays must have.

  Raises:
    ValueError: naming `where` and what was expected.
  """
  expected = ("phase",) + tuple(FIELDS)
  missing = [key for key in expected if key not in samples]
  if missing:
    raise ValueError(f"{where}: missing arrays {missing}; a motion needs {list(expected)}")
  clean = {}
  try:
    phase = np.asarray(samples["phase"], dtype=np.float64)
  except (TypeError, ValueError) as error:
    raise ValueError(f"{where}: 'phase' must be numeric ({error})") from error
  if phase.ndim != 1 or len(phase) < 2:
    raise ValueError(f"{where}: 'phase' must have shape (K,) with K >= 2; got {phase.shape}")
  if not np.all(np.isfinite(phase)):
    raise ValueError(f"{where}: 'phase' must be finite")
  if phase[0] != 0.0 or phase[-1] >= 1.0 or np.any(np.diff(phase) <= 0.0):
    raise ValueError(
      f"{where}: 'phase' must start at 0, increase strictly and stay below 1; "
      f"got {phase[0]} .. {phase[-1]}"
    )
  count = len(phase)
  clean["phase"] = phase
  for key, trailing in field_shapes(character).items():
    shape = (count,) + trailing
    raw = np.asarray(samples[key])
    if raw.shape != shape:
      raise ValueError(
        f"{where}: {key!r} must have shape {shape} (K={count}, character {character!r}); "
        f"got {raw.shape}"
      )
    if key == "foot_contacts":
      if raw.dtype != np.bool_ and not np.all((raw == 0) | (raw == 1)):
        raise ValueError(f"{where}: 'foot_contacts' must be booleans (or 0/1)")
      clean[key] = raw.astype(np.bool_)
      continue
    try:
      value = raw.astype(np.float64)
    except (TypeError, ValueError) as error:
      raise ValueError(f"{where}: {key!r} must be numeric ({error})") from error
    if not np.all(np.isfinite(value)):
      raise ValueError(f"{where}: {key!r} has non-finite values")
    clean[key] = value
  norms = np.linalg.norm(clean["root_orientation"], axis=-1)
  if np.any(np.abs(norms - 1.0) > 1e-6):
    raise ValueError(f"{where}: 'root_orientation' must hold unit quaternions (wxyz)")
  for value in clean.values():
    value.setflags(write=False)
  return clean


# The speed directive's range, as factors of a motion's mean speed, unless it says its own.
DEFAULT_SPEED_FACTORS = (0.75, 1.25)


def check_speed_range(speed_range, speed, where):
  """The read-only (2,) speed directive range of a motion of mean `speed` m/s: the default
  (`DEFAULT_SPEED_FACTORS` times the speed) for None, else `speed_range` checked."""
  if speed_range is None:
    values = np.asarray(DEFAULT_SPEED_FACTORS, dtype=np.float64) * max(speed, 0.0)
  else:
    values = np.asarray(speed_range, dtype=np.float64)
    tolerance = 1e-6 * max(1.0, abs(speed))
    if values.shape != (2,) or not np.all(np.isfinite(values)):
      raise ValueError(f"{where}: speed_range must be two finite speeds (low, high) in m/s")
    low, high = values
    if not (0.0 <= low <= speed + tolerance and speed - tolerance <= high):
      raise ValueError(
        f"{where}: speed_range must hold the mean speed {speed:.3f} m/s with 0 <= low <= "
        f"high; got ({low}, {high})"
      )
    if speed <= 0.0 and high > 0.0:
      raise ValueError(f"{where}: a motion in place has the speed range (0, 0); got {values}")
  values.setflags(write=False)
  return values


class Motion:
  """One cycle of a reference motion; every query takes phases of any shape.

  Every query also takes an optional `speed` (m/s, broadcastable to the phases): the
  commanded forward speed. One cycle serves every speed here; a `StrideScaledMotion`
  answers with its cycles blended by speed.

  Attributes:
    name: the motion's name.
    period: duration of one cycle, seconds.
    speed: mean forward speed, m/s (the root's x advances `speed * period` per cycle).
    samples: the read-only tabulated arrays (the clip format's), keyed by field name.
    character: the name of the registered `Character` the motion is for.
    speed_range: (low, high) m/s, read-only: the forward speeds a template of this motion
      is trained and evaluated to follow (the speed directive's range).
  """

  def __init__(
    self, name, period, samples, where=None, character=characters.DEFAULT, speed_range=None
  ):
    """A motion from tabulated samples (see `tmt_dmc.motions.clip` for the layout).

    Args:
      name: the motion's name.
      period: seconds per cycle, positive.
      samples: a mapping with "phase" (K,) and every array of `FIELDS`.
      where: where the samples came from, for error messages (default: the name).
      character: the name of the registered `Character` the motion is for.
      speed_range: (low, high) m/s of the speed directive, with low <= speed <= high;
        default `DEFAULT_SPEED_FACTORS` times the speed ((0, 0) for a motion in place).
    """
    where = where or f"motion {name!r}"
    period = float(period)
    if not (np.isfinite(period) and period > 0.0):
      raise ValueError(f"{where}: period must be a positive number of seconds; got {period}")
    self.name = str(name)
    self.period = period
    self.character = characters.get(character).name
    self.samples = validate_samples(samples, where, self.character)
    phase = self.samples["phase"]
    # Extended by one wrapped sample, so that the last interval closes the cycle.
    self._knots = np.append(phase, 1.0)
    self._tables = {
      key: np.concatenate([value, value[:1]], axis=0)
      for key, value in self.samples.items()
      if key != "phase"
    }
    # Quaternions q and -q are one rotation: align each with its predecessor so that
    # interpolation takes the short way round.
    quats = self._tables["root_orientation"].copy()
    for k in range(1, len(quats)):
      if np.dot(quats[k], quats[k - 1]) < 0.0:
        quats[k] = -quats[k]
    self._tables["root_orientation"] = quats
    # Root x and y: the exact integral of the linearly interpolated velocity.
    velocity = self._tables["root_velocity"][:, :2]
    widths = np.diff(self._knots)[:, None] * self.period
    steps = 0.5 * (velocity[:-1] + velocity[1:]) * widths
    self._travel = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    self.speed = float(self._travel[-1, 0] / self.period)
    self.speed_range = check_speed_range(speed_range, self.speed, where)

  def __repr__(self):
    return f"Motion({self.name!r}, period={self.period:.3f} s, speed={self.speed:.3f} m/s)"

  def mean_speed(self, speed=None):
    """The mean forward speed, m/s, of the cycle that `speed` selects: this one's."""
    del speed
    return self.speed

  @property
  def num_samples(self):
    return len(self.samples["phase"])

  # ---- interpolation ---------------------------------------------------------------

  def _locate(self, phase):
    phase = check_phase(phase)
    index = np.clip(np.searchsorted(self._knots, phase, side="right") - 1, 0, self.num_samples - 1)
    fraction = (phase - self._knots[index]) / (self._knots[index + 1] - self._knots[index])
    return index, fraction

  def _interpolate(self, key, phase, speed=None):
    del speed  # one cycle serves every speed; see `StrideScaledMotion`
    index, fraction = self._locate(phase)
    table = self._tables[key]
    weight = fraction.reshape(fraction.shape + (1,) * (table.ndim - 1))
    return (1.0 - weight) * table[index] + weight * table[index + 1]

  def joint_angles(self, phase, speed=None):
    """(..., J) joint angles, radians, in the character's joint order."""
    return self._interpolate("joint_angles", phase, speed)

  def joint_velocities(self, phase, speed=None):
    """(..., J) joint velocities, rad/s, in the character's joint order."""
    return self._interpolate("joint_velocities", phase, speed)

  def root_height(self, phase, speed=None):
    """(...) height of the root (torso origin) above the ground, metres."""
    return self._interpolate("root_height", phase, speed)

  def root_orientation(self, phase, speed=None):
    """(..., 4) unit wxyz quaternion of the torso in the heading frame."""
    quat = self._interpolate("root_orientation", phase, speed)
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)

  def root_velocity(self, phase, speed=None):
    """(..., 3) linear velocity of the root in the heading frame, m/s."""
    return self._interpolate("root_velocity", phase, speed)

  def root_angular_velocity(self, phase, speed=None):
    """(..., 3) angular velocity of the root in the heading frame, rad/s."""
    return self._interpolate("root_angular_velocity", phase, speed)

  def foot_positions(self, phase, speed=None):
    """(..., 4, 3) foot-sphere centres in the heading frame (z: height above ground)."""
    return self._interpolate("foot_positions", phase, speed)

  def foot_contacts(self, phase, speed=None):
    """(..., F) booleans in the character's feet order: the nearest sample's contact flags."""
    index, fraction = self._locate(phase)
    nearest = np.where(fraction < 0.5, index, index + 1)
    return self._tables["foot_contacts"][nearest]

  def root_position(self, phase, speed=None):
    """(..., 3) root position: x, y travelled since phase 0 (heading frame), z the height."""
    index, fraction = self._locate(phase)
    velocity = self._tables["root_velocity"][:, :2]
    width = (self._knots[index + 1] - self._knots[index]) * self.period
    t = fraction[..., None]
    start, end = velocity[index], velocity[index + 1]
    travelled = self._travel[index] + width[..., None] * (start * t + 0.5 * (end - start) * t * t)
    return np.concatenate([travelled, self.root_height(phase)[..., None]], axis=-1)

  def state(self, phase, speed=None):
    """Every interpolated quantity at `phase`, as a dict (one lookup for all of them)."""
    index, fraction = self._locate(phase)
    out = {}
    for key, table in self._tables.items():
      if key == "foot_contacts":
        out[key] = table[np.where(fraction < 0.5, index, index + 1)]
        continue
      weight = fraction.reshape(fraction.shape + (1,) * (table.ndim - 1))
      out[key] = (1.0 - weight) * table[index] + weight * table[index + 1]
    out["root_orientation"] /= np.linalg.norm(out["root_orientation"], axis=-1, keepdims=True)
    return out


class StrideScaledMotion(Motion):
  """A motion whose stride grows with the commanded speed, at one period.

  It holds cycles of one gait tabulated at several mean speeds (same period and phases;
  the stride differs) and answers a query at `speed` by blending the two cycles around it
  linearly, the speed clipped to the tabulated range. Without `speed` it is its nominal
  cycle, so code that knows no directive sees a plain `Motion`.

  The cycles may share one footfall schedule (a generated family) or have each its own,
  with as many stances per foot in every cycle (a recorded one, `templates.recording`: a
  gait's stances shorten as it speeds up). Then each stance's touchdown and lift-off
  phases blend with the speed like the rest (`shared_footfalls` is False).

  Why: with one cycle, a template asked to run faster than the cycle's speed must take
  longer strides than its reference's, and the pose and end-effector terms of the
  imitation reward pay it to run at the cycle's speed instead (the canter's speed error
  was +0.11 m/s at the bottom of its range and -0.16 at the top).

  Attributes:
    cycles: the tabulated `Motion`s, by increasing speed.
    speeds: their mean speeds, (C,).
  """

  def __init__(self, cycles, nominal_speed, speed_range=None):
    cycles = sorted(cycles, key=lambda cycle: cycle.speed)
    if len(cycles) < 2:
      raise ValueError(f"a stride-scaled motion needs at least two cycles; got {len(cycles)}")
    speeds = np.array([cycle.speed for cycle in cycles])
    nominal = int(np.argmin(np.abs(speeds - nominal_speed)))
    base = cycles[nominal]
    where = f"stride-scaled motion {base.name!r}"
    if abs(speeds[nominal] - nominal_speed) > 1e-6:
      raise ValueError(f"{where}: no cycle at the nominal speed {nominal_speed} (has {speeds})")
    if np.any(np.diff(speeds) <= 0.0):
      raise ValueError(f"{where}: cycle speeds must differ; got {speeds}")
    for cycle in cycles:
      if cycle.character != base.character:
        raise ValueError(f"{where}: every cycle needs the character {base.character!r}")
      if cycle.name != base.name or abs(cycle.period - base.period) > 1e-12:
        raise ValueError(f"{where}: every cycle needs its name and period {base.period} s")
      if not np.array_equal(cycle.samples["phase"], base.samples["phase"]):
        raise ValueError(f"{where}: every cycle needs the same phases")
    super().__init__(
      base.name,
      base.period,
      base.samples,
      where,
      character=base.character,
      speed_range=speed_range,
    )
    self.cycles = tuple(cycles)
    self.speeds = speeds
    self.speeds.setflags(write=False)
    self.shared_footfalls = all(
      np.array_equal(cycle.samples["foot_contacts"], base.samples["foot_contacts"])
      for cycle in cycles
    )
    self._stances = None if self.shared_footfalls else _stance_windows(self.cycles, nominal, where)

  def __repr__(self):
    return (
      f"StrideScaledMotion({self.name!r}, period={self.period:.3f} s, speed={self.speed:.3f} "
      f"m/s, strides for {self.speeds[0]:.2f}-{self.speeds[-1]:.2f} m/s)"
    )

  def mean_speed(self, speed=None):
    """The mean forward speed of the blended cycle: `speed` clipped to `speeds`' range."""
    if speed is None:
      return self.speed
    return np.clip(np.asarray(speed, dtype=np.float64), self.speeds[0], self.speeds[-1])

  def _weights(self, shape, speed):
    """(C, *shape) blending weights of the cycles at `speed`: two non-zero, summing to 1."""
    speed = np.broadcast_to(self.mean_speed(speed), shape)
    lower = np.clip(np.searchsorted(self.speeds, speed, side="right") - 1, 0, len(self.speeds) - 2)
    fraction = (speed - self.speeds[lower]) / (self.speeds[lower + 1] - self.speeds[lower])
    cycle = np.arange(len(self.speeds)).reshape((-1,) + (1,) * len(shape))
    weights = np.where(cycle == lower, 1.0 - fraction, 0.0)
    weights += np.where(cycle == lower + 1, fraction, 0.0)
    return weights

  def _blend(self, values, weights):
    trailing = values[0].ndim - weights.ndim + 1
    total = 0.0
    for value, weight in zip(values, weights, strict=True):
      total = total + weight.reshape(weight.shape + (1,) * trailing) * value
    return total

  def _interpolate(self, key, phase, speed=None):
    if speed is None:
      return super()._interpolate(key, phase)
    phase = check_phase(phase)
    weights = self._weights(phase.shape, speed)
    values = [cycle._interpolate(key, phase) for cycle in self.cycles]
    return self._blend(values, weights)

  def foot_contacts(self, phase, speed=None):
    """(..., F) stance flags at `speed`: the nominal cycle's without a speed or where the
    cycles share their footfalls, else each stance's blended touchdown and lift-off."""
    if speed is None or self._stances is None:
      return super().foot_contacts(phase)
    phase = check_phase(phase)
    weights = self._weights(phase.shape, speed)
    windows = np.einsum("c...,cfrk->...frk", weights, self._stances)  # (..., F, R, 2)
    since = (phase[..., None, None] - windows[..., 0]) % 1.0
    return np.any(since < windows[..., 1] - windows[..., 0], axis=-1)

  def root_position(self, phase, speed=None):
    if speed is None:
      return super().root_position(phase)
    phase = check_phase(phase)
    weights = self._weights(phase.shape, speed)
    return self._blend([cycle.root_position(phase) for cycle in self.cycles], weights)

  def state(self, phase, speed=None):
    if speed is None:
      return super().state(phase)
    phase = check_phase(phase)
    weights = self._weights(phase.shape, speed)
    states = [cycle.state(phase) for cycle in self.cycles]
    out = {}
    for key in states[0]:
      if key == "foot_contacts":
        out[key] = self.foot_contacts(phase, speed)
        continue
      out[key] = self._blend([state[key] for state in states], weights)
    out["root_orientation"] /= np.linalg.norm(out["root_orientation"], axis=-1, keepdims=True)
    return out


def _stance_runs(contacts, phases):
  """[(touchdown, lift-off)] phases of each circular run of True in `contacts` (K,),
  sampled at `phases` (K,): the midpoints between samples, where the nearest-sample
  lookup of `Motion.foot_contacts` changes; unwrapped, lift-off after touchdown."""
  count = len(contacts)
  if contacts.all():
    return [(0.0, 1.0)]

  def at(i):  # the phase of sample i, counted on past the cycle's ends
    return phases[i % count] + i // count

  runs = []
  for k in range(count):
    if contacts[k] and not contacts[k - 1]:
      end = k
      while contacts[end % count]:
        end += 1
      runs.append((0.5 * (at(k - 1) + at(k)), 0.5 * (at(end - 1) + at(end))))
  return runs


def _stance_windows(cycles, nominal, where):
  """(C, F, R, 2) touchdown and lift-off phases of each cycle's stances, matched to the
  nominal cycle's by the nearest middle and unwrapped near them, for blending."""
  phases = cycles[nominal].samples["phase"]
  runs = [
    [_stance_runs(np.asarray(column), phases) for column in c.samples["foot_contacts"].T]
    for c in cycles
  ]
  feet = len(runs[nominal])
  most = max(len(runs[nominal][f]) for f in range(feet))
  windows = np.zeros((len(cycles), feet, most, 2))
  for f in range(feet):
    reference = runs[nominal][f]
    for c, cycle_runs in enumerate(runs):
      if len(cycle_runs[f]) != len(reference):
        raise ValueError(
          f"{where}: every cycle needs as many stances per foot as the nominal one; foot "
          f"{f} has {len(cycle_runs[f])} at {cycles[c].speed:.3f} m/s, {len(reference)} at "
          "the nominal speed"
        )
      for r, (down, lift) in enumerate(reference):
        middle = 0.5 * (down + lift)
        middles = np.array([0.5 * (start + end) for start, end in cycle_runs[f]])
        nearest = int(np.argmin(np.abs((middles - middle + 0.5) % 1.0 - 0.5)))
        start, end = cycle_runs[f][nearest]
        shift = np.round(middle - middles[nearest])  # whole cycles, to lie near the nominal's
        windows[c, f, r] = (start + shift, end + shift)
  # Feet with fewer stances than the most keep empty (0, 0) windows: never down.
  return windows
