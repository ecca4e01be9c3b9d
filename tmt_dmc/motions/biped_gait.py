"""The biped's procedural cycles: walk, jog, run and stand, as `Motion`s of "biped".

Like the quadruped's generator (`tmt_dmc.motions.gait`), everything is planned in the
world (x forward, z up, the pelvis's heading fixed) and brought into the pelvis frame for
the legs' inverse kinematics (`tmt_dmc.characters.biped_legs`):

- the pelvis moves forward at `speed`, sways over the stance foot, and rises and falls:
  in a walk (duty >= 0.5) highest at mid-stance and lowest in double support (the
  inverted pendulum's arc); in a jog or a run (duty < 0.5) along a ballistic arc in the
  flight and under a half-sine ground force in the stance (zero at touchdown and
  takeoff), whose impulse returns the vertical speed the flight took;
- a foot in stance never slides: it lands on its heel with the toes up (a negative
  `touchdown_pitch`: a walker's heel strike) or on the ball of the foot with the heel up
  (positive: a runner's forefoot strike), rolls about that edge of the sole onto the
  flat foot, stays flat, and rolls about the sole's front edge onto its toes
  (`liftoff_pitch`) before it lifts; its flat foothold is `foothold_offset` ahead of the
  hip at mid-stance;
- a foot in swing: its ankle goes from its lift-off to its next touchdown position (one
  stride ahead) on minimum-jerk profiles, lifted by `swing_height` at `swing_peak` of the
  swing, while the ankle joint turns from its lift-off to its landing angle, so that the
  foot folds with the shin (a runner's heel comes up behind); over the last 40 % of the
  swing the foot turns to its landing pitch;
- the arms swing against the legs (each arm furthest back as its own side's thigh is
  furthest forward), the elbows bending more as the arm comes forward, and the chest
  turns against the pelvis with the arms (the waist's yaw), so that the upper body
  cancels the legs' twist;
- with a flight (`balance_com`), the pelvis moves against the swinging limbs so that the
  whole body's centre of mass, rather than the pelvis, keeps its speed and follows the
  ballistic arc in the air.

Phase 0 is the left foot's touchdown; the right foot's is at phase 0.5. `motion(name)`
tabulates one of the four registered cycles (`PARAMETERS`) into a `Motion`; `export()`
rewrites the shipped clips (`clips/biped_*.npz`) from it.
"""

import dataclasses
import functools
import os

import numpy as np

from tmt_dmc import characters
from tmt_dmc.characters.biped_legs import rotation_y
from tmt_dmc.motions import clip
from tmt_dmc.motions.balance import CentreOfMassBalance, PitchBalance
from tmt_dmc.motions.motion import Motion
from tmt_dmc.motions.registry import register
from tmt_dmc.walkers import biped as biped_walker

CHARACTER = "biped"
GRAVITY = 9.81
DEFAULT_SAMPLES = 240
TOUCHDOWN_PHASES = (0.0, 0.5)  # left, right
# Phase step of the central differences that give velocities (as the quadruped's).
_DERIVATIVE_STEP = 1e-6
# The pitch balance's fixed point converges slowly on the biped: its feet keep their planned
# paths in the world, so the heavy legs turn back against a turning pelvis and only about
# half of a correction's momentum stays (the dog's light legs keep nearly all of it).
PITCH_BALANCE_ITERATIONS = 16
# Rounds of the pitch and the centre-of-mass fits in turn: each moves the other's pose.
PITCH_BALANCE_ROUNDS = 2


@dataclasses.dataclass(frozen=True)
class BipedGaitParameters:
  """One biped cycle. Lengths in metres, angles in radians, times in seconds.

  Attributes:
    name: the motion's name.
    period: one cycle (two steps).
    speed: mean forward speed, m/s.
    duty: the fraction of the cycle each foot is in stance; 1 keeps both down (stand),
      above 0.5 gives double support (walk), below 0.5 a flight (jog, run).
    pelvis_height: the pelvis's mean height (duty >= 0.5), or its height at touchdown
      and takeoff (duty < 0.5).
    height_oscillation: with duty >= 0.5, the amplitude of the pelvis's rise and fall
      (twice a cycle when walking, highest at mid-stance; once a cycle when standing).
    height_peak: with duty >= 0.5, the phase of the pelvis's highest point (default:
      the left foot's mid-stance, half the duty).
    pelvis_pitch: the pelvis's forward tilt (positive leans forward).
    lateral_sway: amplitude of the pelvis's sideways shift towards the stance foot.
    step_width: lateral distance between the feet's centres.
    foothold_offset: how far ahead of the hip at mid-stance the flat foot's centre is.
    touchdown_pitch: the foot's pitch at touchdown (positive toes down): negative lands
      on the heel, positive on the ball of the foot, 0 flat.
    liftoff_pitch: the foot's heel-up angle at lift-off (0: lifts flat).
    toe_off_rate: how fast the heel is still rising at lift-off, as the roll's rate there
      over its mean rate (0: the roll comes to rest, and the foot leaves the ground at
      rest; a runner's ankle leaves it rising, which the swing then carries on).
    flat_start, flat_end: the fractions of the stance at which the foot comes flat
      (the landing roll ends) and the heel lifts (the roll onto the toes begins).
    swing_height: the swing's added lift of the foot's centre.
    swing_peak: where in the swing (0.25..0.75) the lift peaks.
    swing_lag: the timing of the foot's forward travel: minimum-jerk in u ** swing_lag,
      u the swing's fraction (it leaves and lands at rest whatever the value). Above 1
      the foot stays behind longer and reaches forward late; below 1 it follows the
      body sooner after lift-off.
    ankle_timing: the fraction of the swing over which the ankle joint turns from its
      lift-off angle to its landing angle.
    waist_pitch: the chest's forward lean on the pelvis.
    waist_yaw: amplitude of the chest's counter-rotation.
    shoulder_pitch: the arms' mean angle (positive behind the body).
    shoulder_swing: amplitude of the arms' swing.
    shoulder_roll: the arms' outward angle.
    elbow: the elbows' mean angle (negative is flexed).
    elbow_swing: amplitude of the elbows' extra flexion as the arm comes forward.
    balance_com: move the pelvis against the limbs so that the whole body's centre of
      mass (rather than the pelvis) follows the planned path: at constant speed, on the
      ballistic arc in a flight. Gaits with a flight need it (without it, the swinging
      legs would ask the centre of mass to accelerate at a g in the air).
    balance_pitch: turn the pelvis against the limbs so that through each flight the whole
      body's angular momentum about the pitch axis stays constant
      (`motions.balance.PitchBalance`), as nothing in the air can apply a moment; the
      flight still ends at the planned pitch.
    balance_pitch_in_stance: with `balance_pitch`, hold that momentum constant through
      the stance too, so that the ground's force on the foot points at the centre of mass
      (`PitchBalance(whole_cycle=True)`).
    stance_braking: with a flight (duty < 0.5), the pelvis slows over the first half of
      each stance and speeds up over the second, as a spring-mass runner's centre of mass
      does, the ground's force pointing from the foot to it, instead of keeping its speed
      under a vertical force (`BipedGait.braking_offset`); the flight keeps the takeoff's
      speed and the cycle's mean speed is `speed`.
  """

  name: str
  period: float
  speed: float = 0.0
  duty: float = 1.0
  pelvis_height: float = 0.9
  height_oscillation: float = 0.0
  height_peak: float | None = None
  pelvis_pitch: float = 0.0
  lateral_sway: float = 0.0
  step_width: float = 0.18
  foothold_offset: float = 0.0
  touchdown_pitch: float = 0.0
  liftoff_pitch: float = 0.0
  toe_off_rate: float = 0.0
  flat_start: float = 0.0
  flat_end: float = 1.0
  swing_height: float = 0.0
  swing_peak: float = 0.5
  swing_lag: float = 1.0
  ankle_timing: float = 0.7
  waist_pitch: float = 0.0
  waist_yaw: float = 0.0
  shoulder_pitch: float = 0.0
  shoulder_swing: float = 0.0
  shoulder_roll: float = 0.12
  elbow: float = -0.25
  elbow_swing: float = 0.0
  balance_com: bool = False
  balance_pitch: bool = False
  balance_pitch_in_stance: bool = False
  stance_braking: bool = False

  def __post_init__(self):
    where = f"biped gait {self.name!r}"
    if self.balance_pitch_in_stance and not self.balance_pitch:
      raise ValueError(f"{where}: balance_pitch_in_stance needs balance_pitch")
    if self.stance_braking and not self.duty < 0.5:
      raise ValueError(f"{where}: stance_braking needs a flight (duty < 0.5); got {self.duty}")
    if not (np.isfinite(self.period) and self.period > 0.0):
      raise ValueError(f"{where}: period must be positive; got {self.period}")
    if not 0.0 < self.duty <= 1.0:
      raise ValueError(f"{where}: duty must be in (0, 1]; got {self.duty}")
    if self.duty == 1.0 and self.speed != 0.0:
      raise ValueError(f"{where}: with duty 1 the feet never lift, so speed must be 0")
    if not 0.0 <= self.flat_start <= self.flat_end <= 1.0:
      raise ValueError(
        f"{where}: need 0 <= flat_start <= flat_end <= 1; got {self.flat_start}, {self.flat_end}"
      )
    if not 0.0 <= self.toe_off_rate <= 3.0:
      # Above 3 the roll's profile overshoots its lift-off angle on the way.
      raise ValueError(f"{where}: toe_off_rate must be in [0, 3]; got {self.toe_off_rate}")
    if self.swing_lag < 0.5:
      raise ValueError(f"{where}: swing_lag must be at least 0.5; got {self.swing_lag}")
    if not 0.0 < self.ankle_timing <= 1.0:
      raise ValueError(f"{where}: ankle_timing must be in (0, 1]; got {self.ankle_timing}")
    if not 0.25 < self.swing_peak < 0.75:
      # Outside, the lift's profile u^(4 peak) (1 - u)^(4 (1 - peak)) is not flat at an end.
      raise ValueError(f"{where}: swing_peak must be in (0.25, 0.75); got {self.swing_peak}")

  @property
  def stride_length(self):
    return self.speed * self.period

  @property
  def flight_time(self):
    """Seconds with no foot down per step (0 unless duty < 0.5)."""
    return max(0.0, (0.5 - self.duty) * self.period)


def _minimum_jerk(s):
  """0 -> 1 with zero velocity and acceleration at both ends."""
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def _lift(u, peak):
  """0 -> 1 -> 0 over the swing, peaking at `peak`, flat at both ends."""
  rise, fall = 4.0 * peak, 4.0 * (1.0 - peak)
  scale = peak**rise * (1.0 - peak) ** fall
  return u**rise * (1.0 - u) ** fall / scale


def _braking_table(params, samples=2001):
  """(times, offsets) over one step (touchdown at 0): how far a spring-mass runner's
  centre of mass is ahead of the constant-speed path, 0 at mid-stance.

  In stance the ground's force points from the foot to the centre of mass, so its
  distance u ahead of the foot grows as u'' = u (z'' + g) / z, with z the planned height
  and z'' + g the half-sine force per unit mass of `BipedGait.pelvis_height`; u is odd
  about mid-stance (passing over the foot at its slowest), and the flight keeps the
  takeoff's speed. The speed over the foot is the one that covers a step in a step's time.
  """
  stance, flight = params.duty * params.period, params.flight_time
  gait = BipedGait(dataclasses.replace(params, stance_braking=False, balance_com=False))
  half = np.linspace(0.0, 0.5 * stance, samples)  # from mid-stance to takeoff
  step = half[1] - half[0]
  height = gait.pelvis_height((0.5 * stance + half) / params.period)
  rising = _acceleration(gait.pelvis_height, (0.5 * stance + half) / params.period, params.period)
  pull = (rising + GRAVITY) / height
  # u = v S with S'' = pull S, S(0) = 0, S'(0) = 1 (semi-implicit Euler on a fine grid).
  ahead, speed = np.zeros(samples), np.ones(samples)
  for k in range(1, samples):
    speed[k] = speed[k - 1] + step * pull[k - 1] * ahead[k - 1]
    ahead[k] = ahead[k - 1] + step * speed[k]
  over_foot = 0.5 * params.period * params.speed / (2.0 * ahead[-1] + speed[-1] * flight)
  times = np.concatenate([0.5 * stance - half[::-1], 0.5 * stance + half[1:]])
  path = over_foot * np.concatenate([-ahead[::-1], ahead[1:]])
  air = np.linspace(0.0, flight, 64)[1:]
  times = np.concatenate([times, stance + air])
  path = np.concatenate([path, path[-1] + over_foot * speed[-1] * air])
  return times, path - params.speed * (times - 0.5 * stance)


def _acceleration(function, phase, period, step=1e-4):
  """The second time derivative of `function` of phase, by central differences."""
  middle = 2.0 * function(phase)
  return (function(phase + step) - middle + function(phase - step)) / (step * period) ** 2


class BipedGait:
  """Evaluates a `BipedGaitParameters` cycle at any real phase (vectorized)."""

  def __init__(self, params, balance_samples=600):
    """`balance_samples`: the phases the balances' corrections are fitted on."""
    self.params = params
    self.name = params.name
    self.period = params.period
    self.character = characters.get(CHARACTER)
    self._half_length = biped_walker.FOOT_HALF_SIZE[0]
    self._half_height = biped_walker.FOOT_HALF_SIZE[2]
    self._balance = None  # the pelvis's centre-of-mass correction over phase
    self._pitch_balance = None  # and its pitch correction
    self._arm_phase = 0.0
    self._braking = _braking_table(params) if params.stance_braking else None
    if params.speed > 0.0:
      self._arm_phase = self._thigh_forward_phase()
    fit = {"samples": balance_samples, "harmonics": min(80, balance_samples // 6)}
    if params.balance_com:
      # The planned trajectory (forward at constant speed, the height model, the sway)
      # is the whole body's centre of mass, less its mean offset from the pelvis.
      self._balance = CentreOfMassBalance()  # zero until fitted
      self._balance.fit(CHARACTER, self.joint_angles, self.pelvis_pitch, **fit)
    if params.balance_pitch:
      self._pitch_balance = PitchBalance(whole_cycle=params.balance_pitch_in_stance)
      for _ in range(PITCH_BALANCE_ROUNDS):
        self._pitch_balance.fit(self, iterations=PITCH_BALANCE_ITERATIONS, **fit)
        if params.balance_com:  # the centre of mass's offset depends on the pitch
          self._balance.fit(CHARACTER, self.joint_angles, self.pelvis_pitch, **fit)

  def _thigh_forward_phase(self, samples=240):
    """The phase at which the left thigh swings furthest forward (its hip pitch's
    fundamental at its minimum): where the left arm is furthest back."""
    phase = np.arange(samples) / samples
    left_hip = self.joint_angles(phase)[:, self.character.joint_names.index("left_hip_pitch")]
    fundamental = np.mean(left_hip * np.exp(-2j * np.pi * phase))
    return float(np.mod(-np.angle(fundamental) / (2.0 * np.pi) + 0.5, 1.0))

  # ---- pelvis --------------------------------------------------------------------

  def pelvis_height(self, phase):
    """(...) the planned height: the pelvis's, before the centre-of-mass correction."""
    p = self.params
    phase = np.asarray(phase, dtype=np.float64)
    if p.duty >= 0.5:
      frequency = 2.0 if p.duty < 1.0 else 1.0
      peak = 0.5 * p.duty if p.duty < 1.0 else 0.0
      peak = peak if p.height_peak is None else p.height_peak
      return p.pelvis_height + p.height_oscillation * np.cos(
        2.0 * np.pi * frequency * (phase - peak)
      )
    # Each step: a stance under a half-sine force, then a ballistic flight.
    stance, flight = p.duty * p.period, p.flight_time
    rise = 0.5 * GRAVITY * flight  # vertical speed at takeoff
    omega = np.pi / stance
    force = 0.5 * omega * (2.0 * rise + GRAVITY * stance)  # peak force per unit mass
    tau = np.mod(phase, 0.5) * p.period
    in_stance = tau < stance
    down = (
      -rise * tau - 0.5 * GRAVITY * tau**2 + force / omega * (tau - np.sin(omega * tau) / omega)
    )
    air = tau - stance
    up = rise * air - 0.5 * GRAVITY * air**2
    return p.pelvis_height + np.where(in_stance, down, up)

  def pelvis_position(self, phase):
    """(..., 3) pelvis (torso origin) position in the world, about 0 in x at phase 0."""
    p = self.params
    phase = np.asarray(phase, dtype=np.float64)
    sway = p.lateral_sway * np.cos(2.0 * np.pi * (phase - 0.5 * p.duty))
    forward = p.stride_length * phase + self.braking_offset(phase)
    planned = np.stack([forward, sway, self.pelvis_height(phase)], -1)
    return planned if self._balance is None else planned - self._balance(phase)

  def braking_offset(self, phase):
    """(...) metres the planned pelvis is ahead of the constant-speed path (`stance_braking`;
    0 at each mid-stance, so the footholds keep their place under it), else zeros."""
    phase = np.asarray(phase, dtype=np.float64)
    if self._braking is None:
      return np.zeros_like(phase)
    times, offsets = self._braking
    return np.interp(np.mod(phase, 0.5) * self.period, times, offsets)

  def pelvis_pitch(self, phase):
    """(...) the pelvis's forward tilt, radians: the planned one, then the pitch balance's."""
    planned = np.full_like(np.asarray(phase, dtype=np.float64), self.params.pelvis_pitch)
    return planned if self._pitch_balance is None else planned + self._pitch_balance(phase)[..., 0]

  root_pitch = pelvis_pitch  # the name `PitchBalance` reads

  def pelvis_orientation(self, phase):
    half = 0.5 * self.pelvis_pitch(phase)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, np.sin(half), zero], -1)

  # ---- feet ----------------------------------------------------------------------

  def foot_contacts(self, phase):
    """(..., 2) True where a foot is in stance, left then right."""
    phase = np.asarray(phase, dtype=np.float64)[..., None]
    return np.mod(phase - np.array(TOUCHDOWN_PHASES), 1.0) < self.params.duty

  def _toe_roll(self, s):
    """0 -> 1 over the heel's rise, from rest, ending at `toe_off_rate` (per unit s)."""
    return _minimum_jerk(s) + self.params.toe_off_rate * (s**3 - s**2)

  def _stance_pose(self, sigma, foothold_x, side_y):
    """Foot centre (..., 3) and pitch (...) at stance fraction `sigma`, rolling without slip."""
    p = self.params
    a, h = self._half_length, self._half_height
    landing = np.clip(sigma / max(p.flat_start, 1e-12), 0.0, 1.0)
    rising = np.clip((sigma - p.flat_end) / max(1.0 - p.flat_end, 1e-12), 0.0, 1.0)
    pitch = np.where(
      sigma < p.flat_start,
      p.touchdown_pitch * (1.0 - _minimum_jerk(landing)),
      np.where(sigma > p.flat_end, p.liftoff_pitch * self._toe_roll(rising), 0.0),
    )
    cos, sin = np.cos(pitch), np.sin(pitch)
    # The pivot edge stays put: the sole's back edge (a heel landing) or its front edge
    # (a forefoot landing, the roll onto the toes). `lever` is the centre's x from it.
    landing_lever = a if p.touchdown_pitch <= 0.0 else -a
    lever = np.where(sigma < p.flat_start, landing_lever, np.where(sigma > p.flat_end, -a, 0.0))
    pivot_x = foothold_x - lever
    x = pivot_x + lever * cos + h * sin
    z = -lever * sin + h * cos
    return np.stack([x, np.broadcast_to(side_y, x.shape), z], -1), pitch

  def _foot(self, phase, foot):
    """World centre (..., 3) and pitch (...) of foot 0 (left) or 1 (right)."""
    p = self.params
    local = np.mod(phase - TOUCHDOWN_PHASES[foot], 1.0)
    start = phase - local
    side_y = (0.5 - foot) * p.step_width
    foothold = p.stride_length * (start + 0.5 * p.duty) + p.foothold_offset
    if p.duty >= 1.0:
      return self._stance_pose(np.full_like(phase, 0.5), foothold, side_y)
    sigma = np.minimum(local / p.duty, 1.0)
    stance_centre, stance_pitch = self._stance_pose(sigma, foothold, side_y)
    u = np.clip((local - p.duty) / (1.0 - p.duty), 0.0, 1.0)
    swing_centre, swing_pitch = self._swing_pose(u, start, foothold, side_y)
    in_stance = local < p.duty
    return (
      np.where(in_stance[..., None], stance_centre, swing_centre),
      np.where(in_stance, stance_pitch, swing_pitch),
    )

  def _swing_pose(self, u, start, foothold, side_y):
    """Foot centre and pitch at swing fraction `u` of the cycle that began at `start`.

    The ankle travels from its lift-off to its touchdown position (lifted on the way)
    and the ankle joint's angle turns between its values there, so that the foot
    follows the shin as it folds under a running body rather than staying level; the
    foot then turns to its landing pitch for the touchdown.
    """
    p = self.params
    liftoff, touchdown = start + p.duty, start + 1.0
    off_centre, off_pitch = self._stance_pose(np.ones_like(u), foothold, side_y)
    on_centre, on_pitch = self._stance_pose(np.zeros_like(u), foothold + p.stride_length, side_y)
    off_ankle, on_ankle = self._ankle(off_centre, off_pitch), self._ankle(on_centre, on_pitch)
    off_joint = off_pitch - self._shin_pitch(off_ankle, liftoff)
    on_joint = on_pitch - self._shin_pitch(on_ankle, touchdown)
    blend = _minimum_jerk(u)
    ankle = off_ankle + blend[..., None] * (on_ankle - off_ankle)
    travel = _minimum_jerk(u**p.swing_lag)
    ankle[..., 0] = off_ankle[..., 0] + travel * (on_ankle[..., 0] - off_ankle[..., 0])
    ankle[..., 2] += p.swing_height * _lift(u, p.swing_peak)
    if p.toe_off_rate > 0.0:
      # The ankle leaves the ground moving as the toe roll left it, and the swing carries
      # that velocity on, fading: u (1 - u)^3 starts at slope 1 and ends flat at 0.
      ankle += self._toe_off_velocity(foothold, side_y) * self._swing_carry(u)[..., None]
    phase = liftoff + u * (touchdown - liftoff)
    turn = _minimum_jerk(np.minimum(u / p.ankle_timing, 1.0))
    joint = off_joint + turn * (on_joint - off_joint)
    # Over the last 40 % the foot turns to its landing pitch in the world, so that it
    # comes down as it will land rather than heel (or toes) first below the ground.
    landing = _minimum_jerk(np.clip((u - 0.6) / 0.4, 0.0, 1.0))
    pitch = (1.0 - landing) * (self._shin_pitch(ankle, phase) + joint) + landing * on_pitch
    return ankle + self._foot_offset(pitch), pitch

  def _toe_off_velocity(self, foothold, side_y, step=1e-6):
    """(..., 3) the ankle's velocity (m/s) as the stance ends: the toe roll's."""
    p = self.params
    ends = [self._stance_pose(np.full_like(foothold, 1.0 - d), foothold, side_y) for d in (step, 0)]
    before, after = (self._ankle(centre, pitch) for centre, pitch in ends)
    return (after - before) / (step * p.duty * p.period)

  def _swing_carry(self, u):
    """Seconds of the lift-off velocity carried at swing fraction `u`."""
    return (1.0 - self.params.duty) * self.period * u * (1.0 - u) ** 3

  def _foot_offset(self, pitch):
    """(..., 3) the foot centre from the ankle, for a foot pitched by `pitch`."""
    x, _, z = biped_walker.FOOT_CENTRE
    cos, sin = np.cos(pitch), np.sin(pitch)
    return np.stack([x * cos + z * sin, np.zeros_like(pitch), -x * sin + z * cos], -1)

  def _ankle(self, centre, pitch):
    return centre - self._foot_offset(pitch)

  def _shin_pitch(self, ankle, phase):
    """(...) the shin's pitch in the world for an ankle at `ankle` (sagittal-plane IK)."""
    limbs = self.character.limbs
    thigh, shin = limbs.thigh_length, limbs.shin_length
    pelvis, tilt = self.pelvis_position(phase), self.pelvis_pitch(phase)
    cos, sin = np.cos(tilt), np.sin(tilt)
    dx, dz = ankle[..., 0] - pelvis[..., 0], ankle[..., 2] - pelvis[..., 2]
    # Into the pelvis frame (hips on its y axis), then the two-link chain.
    x, z = dx * cos - dz * sin, dx * sin + dz * cos
    reach = np.sqrt(x**2 + z**2)
    knee = np.arccos(np.clip((reach**2 - thigh**2 - shin**2) / (2 * thigh * shin), -1.0, 1.0))
    hip = np.arctan2(-x, -z) - np.arctan2(shin * np.sin(knee), thigh + shin * np.cos(knee))
    return tilt + hip + knee

  def foot_poses_world(self, phase):
    """(centres (..., 2, 3), pitches (..., 2)) of the feet in the world."""
    phase = np.asarray(phase, dtype=np.float64)
    feet = [self._foot(phase, foot) for foot in (0, 1)]
    return np.stack([f[0] for f in feet], -2), np.stack([f[1] for f in feet], -1)

  def foot_positions(self, phase):
    """(..., 2, 3) foot centres in the heading frame: the world less the pelvis's x, y."""
    centres, _ = self.foot_poses_world(phase)
    ground = self.pelvis_position(phase)
    ground[..., 2] = 0.0
    return centres - ground[..., None, :]

  # ---- joints --------------------------------------------------------------------

  def upper_body(self, phase):
    """(..., J) the waist and arm angles (the legs' entries nominal)."""
    p = self.params
    phase = np.asarray(phase, dtype=np.float64)
    names = self.character.joint_names
    out = np.broadcast_to(self.character.nominal_pose(), phase.shape + (len(names),)).copy()
    # +1 with the left thigh furthest forward: the left arm back, the right arm forward.
    swing = np.cos(2.0 * np.pi * (phase - self._arm_phase))
    values = {
      "waist_pitch": p.waist_pitch,
      "waist_roll": 0.0,
      "waist_yaw": p.waist_yaw * swing,
      "left_shoulder_pitch": p.shoulder_pitch + p.shoulder_swing * swing,
      "right_shoulder_pitch": p.shoulder_pitch - p.shoulder_swing * swing,
      "left_shoulder_roll": p.shoulder_roll,
      "right_shoulder_roll": -p.shoulder_roll,
      "left_elbow": p.elbow + p.elbow_swing * swing,
      "right_elbow": p.elbow - p.elbow_swing * swing,
    }
    for name, value in values.items():
      out[..., names.index(name)] = value
    return out

  def joint_angles(self, phase):
    """(..., J) joint angles in the biped's joint order: leg IK plus the upper body."""
    phase = np.asarray(phase, dtype=np.float64)
    centres, pitches = self.foot_poses_world(phase)
    pelvis = self.pelvis_position(phase)
    tilt = self.pelvis_pitch(phase)
    # Into the pelvis frame: undo the pelvis's pitch about y.
    undo = rotation_y(-tilt)[..., None, :, :]
    relative = np.einsum("...ij,...j->...i", undo, centres - pelvis[..., None, :])
    rotations = rotation_y(pitches - tilt[..., None])
    try:
      return self.character.limbs.inverse_kinematics(
        relative, rotations, other_joints=self.upper_body(phase)
      )
    except ValueError as error:
      raise ValueError(f"motion {self.name!r}: {error}") from error

  # ---- velocities and tabulation -------------------------------------------------

  def _rate(self, function, phase):
    step = _DERIVATIVE_STEP
    return (function(phase + step) - function(phase - step)) / (2.0 * step * self.period)

  def samples(self, num_samples=DEFAULT_SAMPLES):
    """One cycle at phases k / num_samples: a dict in the clip format's layout."""
    phase = np.arange(num_samples) / num_samples
    pitch_rate = self._rate(self.pelvis_pitch, phase)
    zero = np.zeros_like(pitch_rate)
    return {
      "phase": phase,
      "joint_angles": self.joint_angles(phase),
      "joint_velocities": self._rate(self.joint_angles, phase),
      "root_height": self.pelvis_position(phase)[..., 2],
      "root_orientation": self.pelvis_orientation(phase),
      "root_velocity": self._rate(self.pelvis_position, phase),
      "root_angular_velocity": np.stack([zero, pitch_rate, zero], -1),
      "foot_positions": self.foot_positions(phase),
      "foot_contacts": self.foot_contacts(phase),
    }

  def motion(self, num_samples=DEFAULT_SAMPLES):
    """The cycle tabulated at `num_samples` phases, as a `Motion` of the biped."""
    return Motion(self.name, self.period, self.samples(num_samples), character=CHARACTER)


# ---- the vocabulary -----------------------------------------------------------------


def _walk():
  # 1.2 m/s at 109 steps a minute (a 0.66 m step), 11 % of the cycle in double support
  # per step, landing on the heel; the pelvis rises 3 cm from double support to its
  # highest, just before mid-stance.
  return BipedGaitParameters(
    name="biped_walk",
    period=1.1,
    speed=1.2,
    duty=0.61,
    pelvis_height=0.875,
    height_oscillation=0.015,
    height_peak=0.24,
    lateral_sway=0.02,
    step_width=0.16,
    foothold_offset=-0.05,
    touchdown_pitch=-0.25,
    liftoff_pitch=0.8,
    flat_start=0.15,
    flat_end=0.55,
    swing_height=0.05,
    swing_peak=0.5,
    swing_lag=0.8,
    waist_pitch=0.03,
    waist_yaw=0.06,
    shoulder_pitch=0.05,
    shoulder_swing=0.25,
    elbow=-0.35,
    elbow_swing=0.1,
  )


def _jog():
  # 2.5 m/s at 160 steps a minute (a 0.94 m step), 0.28 s on the ground and 0.10 s in
  # the air per step, landing on the midfoot.
  return BipedGaitParameters(
    name="biped_jog",
    period=0.75,
    speed=2.5,
    duty=0.37,
    pelvis_height=0.88,
    pelvis_pitch=0.05,
    lateral_sway=0.01,
    step_width=0.16,
    foothold_offset=-0.06,
    touchdown_pitch=0.2,
    liftoff_pitch=0.8,
    flat_start=0.2,
    flat_end=0.5,
    swing_height=0.2,
    swing_peak=0.45,
    swing_lag=1.0,
    waist_pitch=0.08,
    waist_yaw=0.1,
    shoulder_swing=0.45,
    elbow=-1.4,
    elbow_swing=0.15,
    balance_com=True,
  )


def _run():
  # 3.5 m/s at 182 steps a minute (a 1.16 m step), 0.20 s on the ground and 0.13 s in
  # the air per step, landing on the forefoot.
  return BipedGaitParameters(
    name="biped_run",
    period=0.66,
    speed=3.5,
    duty=0.3,
    pelvis_height=0.88,
    pelvis_pitch=0.08,
    lateral_sway=0.01,
    step_width=0.16,
    foothold_offset=-0.12,
    touchdown_pitch=0.3,
    liftoff_pitch=1.0,
    flat_start=0.2,
    flat_end=0.4,
    swing_height=0.25,
    swing_peak=0.45,
    swing_lag=0.8,
    waist_pitch=0.1,
    waist_yaw=0.12,
    shoulder_swing=0.6,
    elbow=-1.5,
    elbow_swing=0.15,
    balance_com=True,
  )


def _stand():
  # Quiet stance in the nominal pose, breathing: a 1 mm rise and fall every 2 s (more
  # would bend the nearly straight knees visibly: 1 mm is 0.025 rad of knee).
  biped = characters.get(CHARACTER)
  centre = biped.limbs.forward_kinematics(biped.nominal_pose())[0]
  return BipedGaitParameters(
    name="biped_stand",
    period=2.0,
    pelvis_height=biped.standing_height,
    height_oscillation=0.001,
    step_width=2.0 * centre[1],
    foothold_offset=centre[0],
  )


PARAMETERS = {"biped_walk": _walk, "biped_jog": _jog, "biped_run": _run, "biped_stand": _stand}
MOTIONS = tuple(PARAMETERS)


def parameters(name):
  """The `BipedGaitParameters` of the named biped motion of `MOTIONS`."""
  if name not in PARAMETERS:
    raise ValueError(f"unknown biped motion {name!r}; the biped's are {', '.join(MOTIONS)}")
  return PARAMETERS[name]()


def motion(name, num_samples=DEFAULT_SAMPLES):
  """The named biped motion, tabulated from the generator."""
  return BipedGait(parameters(name)).motion(num_samples)


for _name in MOTIONS:
  register(_name, functools.partial(motion, _name), character="biped")


def export(out_dir=None):
  """Writes the biped's clips (`<name>.npz`, `tmt_dmc.motions.clip`); returns their paths.

  The default directory is the package's `clips/`, where the shipped ones live.
  """
  out_dir = clip.CLIPS_DIR if out_dir is None else out_dir
  os.makedirs(out_dir, exist_ok=True)
  paths = []
  for name in MOTIONS:
    path = os.path.join(out_dir, f"{name}.npz")
    clip.save_clip(motion(name), path)
    paths.append(path)
  return paths
