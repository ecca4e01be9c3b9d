"""The built-in motions as gait parameters: the paper's vocabulary (trot, canter, jump, pace,
stand, sit) and two gaits to grow it with (walk, pronk), which no default vocabulary or
shipped tensor holds.

Periods, speeds and footfall orders follow a dog's (the TMT paper's vocabulary, with the
brief's figures); the geometry is the Go1-proportioned walker's. Phase 0 of every cycle
has a foot on the ground (all four for the trot, pace, jump's stance, stand and sit), so
that a reference state at phase 0 is a sensible episode start.
"""

import dataclasses

import numpy as np

from tmt_dmc import characters
from tmt_dmc.motions.gait import (
  DEFAULT_SAMPLES,
  GRAVITY,
  GaitParameters,
  ballistic_knots,
)

CHARACTER = characters.get("quadruped")
# Root height at which the home pose (0, 0.9, -1.8) puts the feet exactly on the ground.
STAND_BODY_HEIGHT = float(
  CHARACTER.foot_radius - CHARACTER.limbs.leg_fk("front_left", CHARACTER.nominal_pose()[:3])[2]
)


def _trot():
  # Diagonal pairs (FL+HR, FR+HL) in phase; the body bobs twice a cycle, highest at
  # mid-stance.
  return GaitParameters(
    name="trot",
    period=0.48,
    speed=1.0,
    touchdown_phases={"front_left": 0.0, "hind_right": 0.0, "front_right": 0.5, "hind_left": 0.5},
    duty=0.6,
    swing_height=0.07,
    body_height=0.28,
    height_oscillation=0.006,
    height_oscillation_frequency=2,
    height_oscillation_phase=0.3,
  )


def _pace():
  # Lateral pairs (FL+HL, FR+HR) in phase.
  return GaitParameters(
    name="pace",
    period=0.64,
    speed=0.8,
    touchdown_phases={"front_left": 0.0, "hind_left": 0.0, "front_right": 0.5, "hind_right": 0.5},
    duty=0.6,
    swing_height=0.07,
    body_height=0.28,
    height_oscillation=0.005,
    height_oscillation_frequency=2,
    height_oscillation_phase=0.3,
  )


# Canter: three beats (hind_right; hind_left with front_right; front_left), then a
# suspension with no foot down from the leading foreleg's liftoff to the next beat.
CANTER_PERIOD = 0.44
CANTER_DUTY = 0.32
CANTER_BEATS = {"hind_right": 0.0, "hind_left": 0.2, "front_right": 0.2, "front_left": 0.4}
CANTER_LIFTOFF = 0.4 + CANTER_DUTY  # the suspension runs from here to phase 1


def _canter():
  # Written from the first beat, then shifted back by 0.1 so that phase 0 has the hind
  # right foot down rather than falling in the suspension: beats at 0.9, 0.1 and 0.3,
  # the suspension from 0.62 to 0.9.
  shift = -0.1
  liftoff = CANTER_LIFTOFF + shift
  landing = 1.0 + shift
  height = 0.30
  flight = ballistic_knots(liftoff, landing, CANTER_PERIOD, height, height)
  suspension_time = (landing - liftoff) * CANTER_PERIOD
  # Rocking: nose down while the forelegs carry the body, nose up onto the hind foot
  # through the suspension (a constant pitch rate in the air).
  pitch_up, pitch_down = -0.05, 0.04
  pitch_rate = (pitch_up - pitch_down) / suspension_time
  return GaitParameters(
    name="canter",
    period=CANTER_PERIOD,
    speed=1.8,
    touchdown_phases={leg: (phase + shift) % 1.0 for leg, phase in CANTER_BEATS.items()},
    duty=CANTER_DUTY,
    swing_height=0.08,
    swing_follow=0.0,
    height_knots=sorted([flight[1], (0.36 + shift, height - 0.022, 0.0), flight[0]]),
    pitch_knots=sorted(
      [
        (landing % 1.0, pitch_up, pitch_rate),
        (0.5 + shift, 0.07, 0.0),
        (liftoff, pitch_down, pitch_rate),
      ]
    ),
  )


# Jump: a running leap (a pronk at speed, as a springbok stots), the fourth version. The
# earlier ones (in the git history; `benchmarks/results/templates/jump_v3/`) braked on the
# forefeet and pushed off the hind feet alone; their references' inverse dynamics (`python -m tmt_dmc.motions.feasibility`) show why no
# template followed them: a push through the hind feet alone, 0.32 m behind the centre
# of mass, can give the torso its vertical impulse only with a nose-down moment no
# friction cone can balance (1.0-1.5 times the weight unsupplied all through the push).
# Here all four feet land together and push together, so their forces straddle the
# centre of mass, and the forward speed stays constant: the legs only bounce the body up.
# Stance is a spring-mass bounce, z = h - A sin(pi t / T), so that the ground force
# peaks at mid-stance with the feet below the hips.
LEAP_SPEED = 2.4
LEAP_STANCE_TIME = 0.15  # 0.36 m of travel over the planted feet
LEAP_TAKEOFF_SPEED = 1.6  # vertical, m/s: a 0.33 s flight, 0.78 m of travel
LEAP_HEIGHT = 0.28  # root height at touchdown and takeoff
LEAP_FLIGHT_TIME = 2.0 * LEAP_TAKEOFF_SPEED / GRAVITY
LEAP_PERIOD = LEAP_FLIGHT_TIME + LEAP_STANCE_TIME


def _bounce_knots(touchdown, duty, period, stance_time, takeoff_speed, height):
  """Height knots of a four-footed bounce: a spring-mass stance from `touchdown` (a phase)
  lasting `duty` of the cycle, z = height - A sin(pi t / T) over stance_time T, leaving
  the ground at `takeoff_speed` m/s upwards; the flight back to touchdown is the ballistic
  arc the Hermite segment between the takeoff knot and the first stance knot draws."""
  amplitude = takeoff_speed * stance_time / np.pi
  height_knots = []
  for k in range(8):
    t = k / 8 * stance_time
    angle = np.pi * t / stance_time
    height_knots.append(
      (
        (touchdown + t / period) % 1.0,
        height - amplitude * np.sin(angle),
        -takeoff_speed * np.cos(angle),
      )
    )
  takeoff = (touchdown + duty) % 1.0
  height_knots.append((takeoff, height, takeoff_speed))
  return sorted(height_knots)


def _bounce_gait(name, period, speed, stance_time, takeoff_speed, height, swing_height):
  """All four feet down together for `stance_time`, centred on phase 0, in a spring-mass
  bounce (`_bounce_knots`); the rest of the cycle a ballistic flight."""
  duty = stance_time / period
  touchdown = 1.0 - 0.5 * duty
  return GaitParameters(
    name=name,
    period=period,
    speed=speed,
    touchdown_phases=touchdown,
    duty=duty,
    swing_height=swing_height,
    swing_follow=1.0,
    height_knots=_bounce_knots(touchdown, duty, period, stance_time, takeoff_speed, height),
  )


def _jump():
  return _bounce_gait(
    "jump", LEAP_PERIOD, LEAP_SPEED, LEAP_STANCE_TIME, LEAP_TAKEOFF_SPEED, LEAP_HEIGHT, 0.05
  )


# Walk: the four-beat lateral-sequence walk, the slowest gait. Each foot lands a quarter
# cycle after the one before it, hind left, front left, hind right, front right (a hind
# foot, then the foreleg of its side), and stays down for WALK_DUTY of the cycle: three feet
# carry the body at any time, all four for the short overlap after each touchdown.
WALK_DUTY = 0.77
WALK_FOOTFALLS = {"hind_left": 0.0, "front_left": 0.25, "hind_right": 0.5, "front_right": 0.75}


def _walk():
  return GaitParameters(
    name="walk",
    period=0.8,
    speed=0.5,
    touchdown_phases=WALK_FOOTFALLS,
    duty=WALK_DUTY,
    swing_height=0.06,
    body_height=0.28,
    # The body dips a little as each foot lifts: four bobs a cycle.
    height_oscillation=0.002,
    height_oscillation_frequency=4,
    height_oscillation_phase=0.125,
  )


# Pronk: all four feet land and push off together, then a flight phase; a slow, low
# bounce (the jump is the long leap at speed). Built as the jump's stance is: a spring-mass
# bounce centred on phase 0, the flight ballistic.
PRONK_SPEED = 0.6
PRONK_STANCE_TIME = 0.18
PRONK_TAKEOFF_SPEED = 0.9  # vertical, m/s: a 0.18 s flight, 4 cm of rise
PRONK_HEIGHT = 0.28
PRONK_PERIOD = PRONK_STANCE_TIME + 2.0 * PRONK_TAKEOFF_SPEED / GRAVITY


def _pronk():
  # Balanced: in the air the whole body's centre of mass flies the ballistic arc and its
  # angular momentum stays constant (unbalanced, the flight asked the air for 0.23 of the
  # weight: `motions.feasibility`).
  bounce = _bounce_gait(
    "pronk",
    PRONK_PERIOD,
    PRONK_SPEED,
    PRONK_STANCE_TIME,
    PRONK_TAKEOFF_SPEED,
    PRONK_HEIGHT,
    0.04,
  )
  return dataclasses.replace(bounce, balance_com=True, balance_pitch=True)


def _stand():
  # Standing still in the home pose, breathing: a 2 mm rise and fall every 2 s.
  return GaitParameters(
    name="stand",
    period=2.0,
    body_height=STAND_BODY_HEIGHT,
    height_oscillation=0.002,
    height_oscillation_frequency=1,
  )


SIT_PITCH = -0.5  # nose up, 28.6 degrees


def _sit():
  # Hind legs folded under a lowered rear, forelegs straight below the shoulders; the
  # hind feet a little behind the hips keep the knees well off the ground.
  return GaitParameters(
    name="sit",
    period=2.0,
    body_height=0.215,
    body_pitch=SIT_PITCH,
    height_oscillation=0.0015,
    height_oscillation_frequency=1,
    foot_offsets={
      "front_left": (0.0, 0.0),
      "front_right": (0.0, 0.0),
      "hind_left": (-0.02, 0.0),
      "hind_right": (-0.02, 0.0),
    },
  )


_BUILDERS = {
  "trot": _trot,
  "canter": _canter,
  "jump": _jump,
  "pace": _pace,
  "stand": _stand,
  "sit": _sit,
  # Beyond the paper's vocabulary: gaits for growing it (`tmt_dmc.tensor.build --extend`).
  "walk": _walk,
  "pronk": _pronk,
}
MOTIONS = tuple(_BUILDERS)


# Samples per tabulated cycle: about 2 ms apart for the fast gaits. The jump's feet leave
# the ground moving with their hips, so it gets a finer table than 240 would give it.
_SAMPLES = {"jump": 480}


# Motions whose stride scales with the speed directive: cycles tabulated at these speeds
# (the ends of the directive range and the nominal speed; `StrideScaledMotion`). Only the
# canter and the jump: a template trained on one cycle must be retrained on the scaled
# one (its checkpoint's motion hash tells them apart).
STRIDE_SPEED_FACTORS = {"canter": (0.75, 1.0, 1.25), "jump": (0.75, 1.0, 1.25)}


# Built-ins whose shipped reference is recorded from a trained template of the generator's
# cycles (`python -m tmt_dmc.templates.record`), not generated: the generator's canter asks a
# single foot for forces it cannot give, and every template trained on it flew half its
# flight (docs/templates.md#a-reference-recorded-from-the-walker). The shipped clip
# (`clips/<name>.npz`) is a stride family at `stride_speeds(name)`; the generator's cycles,
# the ones its recording started from, stay as `builtin(name, generate=True)`.
RECORDED_MOTIONS = ("canter",)


# Motions whose speed directive spans other factors of their mean speed than the default
# (`motion.DEFAULT_SPEED_FACTORS`, 0.75-1.25): a range the walker's joints can supply.
SPEED_RANGE_FACTORS = {}


def speed_range(name):
  """The (low, high) speed directive range, m/s, of the named motion, or None for the
  default."""
  factors = SPEED_RANGE_FACTORS.get(name)
  if factors is None:
    return None
  return tuple(factor * parameters(name).speed for factor in factors)


def stride_speeds(name):
  """The speeds (m/s) of the named motion's tabulated strides, or () for one cycle."""
  params = parameters(name)
  return tuple(factor * params.speed for factor in STRIDE_SPEED_FACTORS.get(name, ()))


def num_samples(name):
  """How many phases the named motion's table (and shipped clip) samples."""
  parameters(name)  # validates the name
  return _SAMPLES.get(name, DEFAULT_SAMPLES)


def parameters(name):
  """The `GaitParameters` of the named built-in motion of `MOTIONS`."""
  if name not in _BUILDERS:
    raise ValueError(f"unknown built-in motion {name!r}; the built-ins are {', '.join(MOTIONS)}")
  return _BUILDERS[name]()
