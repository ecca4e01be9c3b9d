"""A procedural gait-cycle generator: root trajectory, foot trajectories, then leg IK.

Everything is planned in the world (the heading frame: x forward, z up, the root's
lateral position and yaw fixed at zero), then brought into the torso frame for the
inverse kinematics:

- the root moves forward at `speed` on average (optionally with a per-phase speed
  profile), at a height and pitch given either by a mean plus a cosine oscillation or
  by periodic cubic Hermite knots (phase, value, rate). A cubic Hermite segment between
  knots whose values and rates lie on one parabola reproduces that parabola exactly,
  which is how ballistic flight phases are written (`ballistic_knots`);
- a foot in stance stays exactly where it touched down, at height `foot_radius`: its
  foothold is below its hip midway through the stance (plus a per-leg offset), so it
  moves backwards in the torso frame at exactly the body's speed and never slides,
  whatever the body's height and pitch do;
- a foot in swing moves between consecutive footholds (one stride, `speed * period`,
  apart) on a minimum-jerk profile with a smooth lift of `swing_height`, landing at
  rest; with `swing_follow` > 0 it also carries its hip's own motion (off the straight
  chord between the hip's lift-off and touchdown positions): it leaves the ground with
  a pushing leg and comes down with a falling body, as in a leap.

Phase here is any real number (the cycle repeats; the root's x advances one stride per
cycle). `Gait.motion()` tabulates one cycle into a `Motion`.
"""

import dataclasses

import numpy as np

from tmt_dmc import characters
from tmt_dmc.motions.balance import CentreOfMassBalance, PitchBalance
from tmt_dmc.motions.motion import Motion

GRAVITY = 9.81
DEFAULT_SAMPLES = 240
# Phase step of the central differences that give velocities: small enough to be exact
# to ~1e-8 of the signal, large enough to stay clear of rounding.
_DERIVATIVE_STEP = 1e-6


def _per_leg(value, what, legs, convert=float):
  """A tuple in `legs` order from a scalar, a sequence of one per leg or a dict keyed by leg."""
  if isinstance(value, dict):
    missing = set(legs) - set(value)
    unknown = set(value) - set(legs)
    if missing or unknown:
      raise ValueError(
        f"{what}: expected keys {legs}; missing {missing or '{}'}, unknown {unknown or '{}'}"
      )
    return tuple(convert(value[leg]) for leg in legs)
  if np.ndim(value) == 0 and convert is float:
    return (float(value),) * len(legs)
  values = tuple(value)
  if len(values) != len(legs):
    raise ValueError(f"{what}: expected one value per leg {legs}; got {len(values)}")
  return tuple(convert(v) for v in values)


def _pair(value):
  pair = tuple(float(v) for v in value)
  if len(pair) != 2:
    raise ValueError(f"a foot offset must be (dx, dy); got {value!r}")
  return pair


def _check_knots(knots, width, what):
  if knots is None:
    return None
  knots = tuple(tuple(float(v) for v in knot) for knot in knots)
  if not knots or any(len(knot) != width for knot in knots):
    raise ValueError(f"{what}: expected a non-empty sequence of {width}-tuples")
  phases = np.array([knot[0] for knot in knots])
  if not np.all(np.isfinite(np.array(knots))):
    raise ValueError(f"{what}: knots must be finite")
  if phases[0] < 0.0 or phases[-1] >= 1.0 or np.any(np.diff(phases) <= 0.0):
    raise ValueError(f"{what}: knot phases must be strictly increasing in [0, 1); got {phases}")
  return knots


@dataclasses.dataclass(frozen=True)
class GaitParameters:
  """Everything that defines one gait cycle. Lengths in metres, angles in radians.

  Per-leg fields take a scalar (all legs), one value per foot in the character's `feet`
  order, or a dict keyed by foot name.

  Attributes:
    name: the motion's name.
    period: duration of one cycle, seconds.
    speed: mean forward speed, m/s (the stride length is `speed * period`).
    touchdown_phases: per leg, the phase at which the foot touches down (the legs'
      phase offsets).
    duty: per leg, the fraction of the cycle the foot is in stance; 1 keeps it down.
    swing_height: per leg, the peak lift of the foot in swing.
    swing_follow: 0..1, how much of its hip's motion a swinging foot carries: 0 swings
      it in the world, on its own; 1 makes it leave the ground with its hip and come
      down with it (vertically), as in a leap.
    body_height: mean height of the root (torso origin) above the ground.
    body_pitch: mean pitch, a rotation about the torso's +y axis: positive is nose down.
    height_oscillation: amplitude of the root height's cosine oscillation.
    height_oscillation_frequency: its cycles per gait cycle (2 for a trot).
    height_oscillation_phase: the phase at which the root is highest.
    pitch_oscillation: amplitude of the pitch's cosine oscillation (once per cycle).
    pitch_oscillation_phase: the phase of the largest (most nose-down) pitch.
    height_knots: optional ((phase, height, vertical velocity m/s), ...), a periodic
      cubic Hermite spline replacing `body_height` and its oscillation.
    pitch_knots: optional ((phase, pitch, pitch rate rad/s), ...), likewise for pitch.
    speed_knots: optional ((phase, relative speed), ...), a periodic piecewise-linear
      forward-speed profile, scaled so that its mean is `speed`.
    foot_offsets: per leg, (dx, dy) of the stance foothold from the point below the hip
      at mid-stance (dy from the leg's plane, the limbs' `abduction_offset` outboard of
      the hip); None puts every foothold at (0, 0).
    character: the registered `Character` whose legs walk the gait (three-joint legs).
    balance_com: move the root against the legs so that the whole body's centre of mass,
      rather than the root, follows the planned path (`motions.balance`): in a flight
      the centre of mass flies the ballistic arc, as nothing can push it off.
    balance_pitch: turn the root against the legs so that through each flight the whole
      body's angular momentum stays constant (`motions.balance.PitchBalance`), as nothing
      in the air can apply a moment; the flight still ends at the planned pitch.
  """

  name: str
  period: float
  speed: float = 0.0
  touchdown_phases: object = 0.0
  duty: object = 1.0
  swing_height: object = 0.08
  swing_follow: float = 0.0
  body_height: float = 0.28
  body_pitch: float = 0.0
  height_oscillation: float = 0.0
  height_oscillation_frequency: int = 2
  height_oscillation_phase: float = 0.0
  pitch_oscillation: float = 0.0
  pitch_oscillation_phase: float = 0.0
  height_knots: object = None
  pitch_knots: object = None
  speed_knots: object = None
  foot_offsets: object = None
  character: str = characters.DEFAULT
  balance_com: bool = False
  balance_pitch: bool = False

  def __post_init__(self):
    # Frozen: normalise the flexible inputs in place, once.
    def put(field, value):
      object.__setattr__(self, field, value)

    legs = characters.get(self.character).feet
    put("touchdown_phases", _per_leg(self.touchdown_phases, "touchdown_phases", legs))
    put("duty", _per_leg(self.duty, "duty", legs))
    put("swing_height", _per_leg(self.swing_height, "swing_height", legs))
    offsets = ((0.0, 0.0),) * len(legs) if self.foot_offsets is None else self.foot_offsets
    if isinstance(offsets, dict) or np.ndim(offsets) == 2:
      put("foot_offsets", _per_leg(offsets, "foot_offsets", legs, convert=_pair))
    else:
      raise ValueError(f"foot_offsets: expected one (dx, dy) pair per foot; got {offsets!r}")
    put("height_knots", _check_knots(self.height_knots, 3, "height_knots"))
    put("pitch_knots", _check_knots(self.pitch_knots, 3, "pitch_knots"))
    put("speed_knots", _check_knots(self.speed_knots, 2, "speed_knots"))
    if not (np.isfinite(self.period) and self.period > 0.0):
      raise ValueError(f"{self.name}: period must be positive; got {self.period}")
    if not np.isfinite(self.speed):
      raise ValueError(f"{self.name}: speed must be finite; got {self.speed}")
    for leg, duty in zip(legs, self.duty, strict=True):
      if not 0.0 < duty <= 1.0:
        raise ValueError(f"{self.name}: {leg} duty must be in (0, 1]; got {duty}")
      if duty == 1.0 and self.speed != 0.0:
        raise ValueError(f"{self.name}: {leg} never lifts (duty 1), so speed must be 0")
    if not np.all(np.isfinite(self.touchdown_phases)):
      raise ValueError(f"{self.name}: touchdown phases must be finite")
    if not 0.0 <= self.swing_follow <= 1.0:
      raise ValueError(f"{self.name}: swing_follow must be in [0, 1]; got {self.swing_follow}")
    if self.speed_knots is not None and min(k[1] for k in self.speed_knots) < 0.0:
      raise ValueError(f"{self.name}: relative speeds must be non-negative")
    if int(self.height_oscillation_frequency) != self.height_oscillation_frequency:
      raise ValueError(f"{self.name}: height_oscillation_frequency must be a whole number")

  @property
  def stride_length(self):
    """Forward distance covered in one cycle, metres."""
    return self.speed * self.period


def ballistic_knots(takeoff_phase, landing_phase, period, takeoff_height, landing_height):
  """Two height knots whose Hermite segment is the ballistic arc between them.

  Args:
    takeoff_phase: phase at which the last foot leaves the ground.
    landing_phase: phase at which the first foot lands (may exceed 1 to wrap; the
      returned knot's phase is wrapped into [0, 1)).
    period: cycle duration, seconds.
    takeoff_height, landing_height: root heights at those instants.

  Returns:
    ((takeoff_phase, takeoff_height, vz0), (landing_phase, landing_height, vz1)) with
    vz1 = vz0 - g t and landing_height = takeoff_height + vz0 t - g t^2 / 2, t the flight
    time: a free fall under gravity.
  """
  flight = (landing_phase - takeoff_phase) * period
  if flight <= 0.0:
    raise ValueError(f"landing must come after takeoff; got a flight of {flight} s")
  vertical_speed = (landing_height - takeoff_height) / flight + 0.5 * GRAVITY * flight
  return (
    (takeoff_phase % 1.0, takeoff_height, vertical_speed),
    (landing_phase % 1.0, landing_height, vertical_speed - GRAVITY * flight),
  )


class PeriodicHermite:
  """A periodic cubic Hermite spline of phase, from (phase, value, rate per second) knots."""

  def __init__(self, knots, period):
    knots = np.asarray(knots, dtype=np.float64)
    self._phases = np.append(knots[:, 0], knots[0, 0] + 1.0)
    self._values = np.append(knots[:, 1], knots[0, 1])
    # Rates per second to slopes per unit phase.
    self._slopes = np.append(knots[:, 2], knots[0, 2]) * period

  def __call__(self, phase):
    start = self._phases[0]
    local = start + np.mod(np.asarray(phase, dtype=np.float64) - start, 1.0)
    index = np.clip(
      np.searchsorted(self._phases, local, side="right") - 1, 0, len(self._phases) - 2
    )
    width = self._phases[index + 1] - self._phases[index]
    t = (local - self._phases[index]) / width
    t2, t3 = t * t, t * t * t
    return (
      (2 * t3 - 3 * t2 + 1) * self._values[index]
      + (t3 - 2 * t2 + t) * width * self._slopes[index]
      + (-2 * t3 + 3 * t2) * self._values[index + 1]
      + (t3 - t2) * width * self._slopes[index + 1]
    )


class _ForwardProgress:
  """Root x (metres) at any real phase: the integral of a periodic speed profile."""

  def __init__(self, params):
    self._stride = params.stride_length
    if params.speed_knots is None:
      self._phases = None
      return
    knots = np.asarray(params.speed_knots, dtype=np.float64)
    self._phases = np.append(knots[:, 0], knots[0, 0] + 1.0)
    self._speeds = np.append(knots[:, 1], knots[0, 1])
    widths = np.diff(self._phases)
    areas = 0.5 * (self._speeds[:-1] + self._speeds[1:]) * widths
    self._cumulative = np.concatenate([[0.0], np.cumsum(areas)])
    self._total = self._cumulative[-1]
    if self._total <= 0.0:
      raise ValueError(f"{params.name}: the speed profile must not be zero everywhere")
    self._origin = self._integral(0.0)

  def _integral(self, phase):
    # The profile's integral from its first knot, over whole cycles and the remainder.
    start = self._phases[0]
    cycles = np.floor(phase - start)
    local = phase - cycles
    index = np.clip(
      np.searchsorted(self._phases, local, side="right") - 1, 0, len(self._phases) - 2
    )
    width = self._phases[index + 1] - self._phases[index]
    t = (local - self._phases[index]) / width
    slope = self._speeds[index + 1] - self._speeds[index]
    partial = width * (self._speeds[index] * t + 0.5 * slope * t * t)
    return cycles * self._total + self._cumulative[index] + partial

  def __call__(self, phase):
    phase = np.asarray(phase, dtype=np.float64)
    if self._phases is None:
      return self._stride * phase
    return self._stride * (self._integral(phase) - self._origin) / self._total


def _minimum_jerk(s):
  """0 -> 1 with zero velocity and acceleration at both ends."""
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def _fade(s):
  """1 -> 0 over the swing, late (about 0.77 at mid-swing), zero slope at touchdown."""
  return (1.0 - s * s * s) ** 2


def _lift(s):
  """0 -> 1 -> 0 over the swing, peak at mid-swing, zero slope at both ends."""
  return 16.0 * s * s * (1.0 - s) * (1.0 - s)


class Gait:
  """Evaluates a `GaitParameters` cycle at any real phase (vectorized)."""

  def __init__(self, params, balance_samples=600):
    """`balance_samples`: the phases at which `balance_com`'s correction is fitted (fewer
    are faster and coarser: a search over parameters can use 150)."""
    self.params = params
    self.name = params.name
    self.period = params.period
    self.speed = params.speed
    self._progress = _ForwardProgress(params)
    if params.height_knots is not None:
      self._height = PeriodicHermite(params.height_knots, params.period)
    else:
      self._height = self._height_oscillation
    if params.pitch_knots is not None:
      self._pitch = PeriodicHermite(params.pitch_knots, params.period)
    else:
      self._pitch = self._pitch_oscillation
    self.character = characters.get(params.character)
    limbs = self.character.limbs
    self._hips = np.array(limbs.hip_offsets, dtype=np.float64)
    sides = np.array([1.0 if leg.endswith("left") else -1.0 for leg in limbs.names])
    offsets = np.array(params.foot_offsets)
    self._foothold_y = self._hips[:, 1] + sides * limbs.abduction_offset + offsets[:, 1]
    self._foothold_dx = offsets[:, 0]
    self._balance = None  # both zero until fitted: the first round sees the planned root
    self._pitch_balance = None
    if params.balance_pitch:
      self._pitch_balance = PitchBalance()
    if params.balance_com:
      self._balance = CentreOfMassBalance()
      self._fit_centre_of_mass(balance_samples)
    if params.balance_pitch:
      self._pitch_balance.fit(
        self, samples=balance_samples, harmonics=min(80, balance_samples // 6)
      )
      if params.balance_com:  # the centre of mass's offset depends on the pitch
        self._fit_centre_of_mass(balance_samples)

  def _fit_centre_of_mass(self, samples):
    self._balance.fit(
      self.character.name,
      self.joint_angles,
      self.root_pitch,
      samples=samples,
      harmonics=min(80, samples // 6),
      iterations=5 if samples >= 600 else 3,
    )

  # ---- root ------------------------------------------------------------------------

  def _height_oscillation(self, phase):
    p = self.params
    angle = 2.0 * np.pi * p.height_oscillation_frequency * (phase - p.height_oscillation_phase)
    return p.body_height + p.height_oscillation * np.cos(angle)

  def _pitch_oscillation(self, phase):
    p = self.params
    angle = 2.0 * np.pi * (phase - p.pitch_oscillation_phase)
    return p.body_pitch + p.pitch_oscillation * np.cos(angle)

  def root_position(self, phase):
    """(..., 3) root position in the world; x is 0 at phase 0, y is 0 (both about 0 with
    `balance_com`)."""
    phase = np.asarray(phase, dtype=np.float64)
    planned = np.stack([self._progress(phase), np.zeros_like(phase), self._height(phase)], -1)
    return planned if self._balance is None else planned - self._balance(phase)

  def root_pitch(self, phase):
    """(...) pitch about the torso's +y axis, radians (positive nose down)."""
    pitch = self._pitch(np.asarray(phase, dtype=np.float64))
    return pitch if self._pitch_balance is None else pitch + self._pitch_balance(phase)[..., 0]

  def root_orientation(self, phase):
    """(..., 4) wxyz quaternion of the root: a pure pitch."""
    half = 0.5 * self.root_pitch(phase)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, np.sin(half), zero], -1)

  def hip_positions(self, phase):
    """(..., 4, 3) abduction-joint positions in the world."""
    root = self.root_position(phase)[..., None, :]
    pitch = self.root_pitch(phase)[..., None]
    cos, sin = np.cos(pitch), np.sin(pitch)
    x, y = self._hips[:, 0], self._hips[:, 1]  # the hips' z offset is zero
    return root + np.stack([x * cos, y * np.ones_like(cos), -x * sin], -1)

  # ---- feet ------------------------------------------------------------------------

  def foot_contacts(self, phase):
    """(..., 4) True where a foot is in stance."""
    phase = np.asarray(phase, dtype=np.float64)[..., None]
    local = np.mod(phase - np.array(self.params.touchdown_phases), 1.0)
    return local < np.array(self.params.duty)

  def _foothold_x(self, leg_index, stance_start):
    # Midway between the hip's positions at touchdown and liftoff: the foot's excursion
    # is centred below the hip even when the body's speed changes during the stance.
    duty = self.params.duty[leg_index]
    touchdown = self.hip_positions(stance_start)[..., leg_index, 0]
    liftoff = self.hip_positions(stance_start + duty)[..., leg_index, 0]
    return 0.5 * (touchdown + liftoff) + self._foothold_dx[leg_index]

  def foot_positions_world(self, phase):
    """(..., F, 3) foot-centre positions in the world."""
    phase = np.asarray(phase, dtype=np.float64)
    params = self.params
    stride = params.stride_length
    hips = self.hip_positions(phase)
    feet = []
    for i in range(len(params.duty)):
      duty = params.duty[i]
      local = np.mod(phase - params.touchdown_phases[i], 1.0)
      start = phase - local
      foothold = np.stack(
        [
          self._foothold_x(i, start),
          np.full_like(phase, self._foothold_y[i]),
          np.full_like(phase, self.character.foot_radius),
        ],
        -1,
      )
      if duty >= 1.0:
        feet.append(foothold)
        continue
      s = np.clip((local - duty) / (1.0 - duty), 0.0, 1.0)
      blend = _minimum_jerk(s)[..., None]
      swing = foothold + blend * np.array([stride, 0.0, 0.0])
      if params.swing_follow > 0.0:
        # Carry the hip's deviation from its own chord between liftoff and touchdown.
        # Forwards it fades out, so that the foot lands without sliding; vertically it
        # does not, so that the foot comes down with the falling body as a landing leg
        # does, rather than waiting at the ground for a body still in the air.
        liftoff_hip = self.hip_positions(start + duty)[..., i, :]
        touchdown_hip = self.hip_positions(start + 1.0)[..., i, :]
        chord = liftoff_hip + blend * (touchdown_hip - liftoff_hip)
        deviation = hips[..., i, :] - chord
        deviation[..., 0] *= _fade(s)
        swing = swing + params.swing_follow * deviation
      swing[..., 2] += params.swing_height[i] * _lift(s)
      feet.append(np.where((local < duty)[..., None], foothold, swing))
    return np.stack(feet, axis=-2)

  def foot_positions(self, phase):
    """(..., F, 3) foot centres in the heading frame: the world, less the root's x and y."""
    feet = self.foot_positions_world(phase)
    root = self.root_position(phase)
    root[..., 2] = 0.0
    return feet - root[..., None, :]

  def foot_positions_in_torso(self, phase):
    """(..., F, 3) foot centres in the torso frame, the IK's targets."""
    relative = self.foot_positions_world(phase) - self.root_position(phase)[..., None, :]
    pitch = self.root_pitch(phase)[..., None]
    cos, sin = np.cos(pitch), np.sin(pitch)
    x, y, z = np.moveaxis(relative, -1, 0)
    # The transpose of the pitch rotation about +y.
    return np.stack([x * cos - z * sin, y, x * sin + z * cos], -1)

  def joint_angles(self, phase):
    """(..., J) joint angles in the character's joint order."""
    try:
      return self.character.limbs.inverse_kinematics(self.foot_positions_in_torso(phase))
    except ValueError as error:
      raise ValueError(f"motion {self.name!r}: {error}") from error

  # ---- velocities: central differences of the exact functions ------------------------

  def _rate(self, function, phase):
    phase = np.asarray(phase, dtype=np.float64)
    step = _DERIVATIVE_STEP
    return (function(phase + step) - function(phase - step)) / (2.0 * step * self.period)

  def joint_velocities(self, phase):
    return self._rate(self.joint_angles, phase)

  def root_velocity(self, phase):
    """(..., 3) linear velocity of the root in the heading frame, m/s."""
    return self._rate(self.root_position, phase)

  def root_angular_velocity(self, phase):
    """(..., 3) angular velocity of the root in the heading frame, rad/s."""
    rate = self._rate(self.root_pitch, phase)
    zero = np.zeros_like(rate)
    return np.stack([zero, rate, zero], -1)

  # ---- tabulation ------------------------------------------------------------------

  def samples(self, num_samples=DEFAULT_SAMPLES):
    """One cycle at phases k / num_samples: a dict in the clip format's layout."""
    phase = np.arange(num_samples) / num_samples
    return {
      "phase": phase,
      "joint_angles": self.joint_angles(phase),
      "joint_velocities": self.joint_velocities(phase),
      "root_height": self.root_position(phase)[..., 2],
      "root_orientation": self.root_orientation(phase),
      "root_velocity": self.root_velocity(phase),
      "root_angular_velocity": self.root_angular_velocity(phase),
      "foot_positions": self.foot_positions(phase),
      "foot_contacts": self.foot_contacts(phase),
    }

  def motion(self, num_samples=DEFAULT_SAMPLES):
    """The cycle tabulated at `num_samples` phases, as a `Motion`."""
    return Motion(self.name, self.period, self.samples(num_samples), character=self.character.name)
