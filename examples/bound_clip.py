"""A bound for the dog, written as a user brings a motion: a clip file of its own.

    python -m examples.bound_clip --out=bound.npz
    python -m tmt_dmc.templates.train --motion=bound.npz --templates_dir=my_templates

A little generator of its own (not the package's gait library): the hind pair of feet
lands and lifts together, a short flight, then the fore pair, another flight. In stance
the body dips as on a spring and rocks (nose up over the hind feet, down over the
forefeet); in flight it follows the ballistic arc and turns at a constant rate, as
nothing but gravity acts on it. Stance feet stay where they landed, swing feet move to the
next foothold on a minimum-jerk path, and the joint angles come from the character's leg
inverse kinematics; `tmt_dmc.motions.balance` moves and turns the torso against the
swinging legs so that the flights ask nothing of the air. Only the public API is used:
`tmt_dmc.characters` for the leg geometry, `tmt_dmc.motions` for the balance, the clip
format (see `tmt_dmc/motions/clip.py`) and the registry.
"""

import numpy as np
from absl import app, flags

from tmt_dmc import characters, motions

NAME = "bound"
SAMPLES = 200
PERIOD = 0.4  # s
SPEED = 1.0  # m/s: a 0.4 m stride
DUTY = 0.35  # of the cycle, each foot
GRAVITY = 9.81
HIND_TOUCHDOWN = 0.9  # phase; the fore pair lands half a cycle later
TOUCHDOWN = {"hind": HIND_TOUCHDOWN, "front": (HIND_TOUCHDOWN + 0.5) % 1.0}
SWING_HEIGHT = 0.07  # m
BODY_HEIGHT = 0.29  # m, at touchdown and takeoff
PITCH = 0.125  # rad: the largest nose-up (over the hind feet) and nose-down (the forefeet)
INSET = 0.15  # m: the footholds this much nearer the middle than below the hips
STANCE_S = DUTY * PERIOD
FLIGHT_S = (0.5 - DUTY) * PERIOD
TAKEOFF_SPEED = GRAVITY * FLIGHT_S / 2  # vertical, m/s: a flight that lands where it left
PITCH_RATE = 2 * PITCH / (FLIGHT_S + 2 * STANCE_S / np.pi)  # rad/s in flight


def minimum_jerk(s):
  return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def body(phase):
  """Root height (m) and pitch (rad, positive nose down) at `phase`."""
  u = (phase - HIND_TOUCHDOWN) % 1.0  # phase since the hind pair landed
  half = u >= 0.5  # the fore pair's half of the cycle
  t = (u - 0.5 * half) * PERIOD  # seconds into this half
  stance = t < STANCE_S
  flight_t = t - STANCE_S
  dip = np.sin(np.pi * np.minimum(t, STANCE_S) / STANCE_S)
  height = np.where(
    stance,
    BODY_HEIGHT - TAKEOFF_SPEED * STANCE_S / np.pi * dip,
    BODY_HEIGHT + TAKEOFF_SPEED * flight_t - GRAVITY * flight_t**2 / 2,
  )
  # Over the hind feet the nose rises to -PITCH and comes back, then turns down through
  # the flight; the fore half mirrors it.
  sign = np.where(half, 1.0, -1.0)
  swing = PITCH_RATE * STANCE_S / np.pi
  level = PITCH - swing  # |pitch| at touchdown and takeoff
  pitch = sign * np.where(stance, level + swing * dip, level - PITCH_RATE * flight_t)
  return height, pitch


def feet(phase, dog):
  """Foot centres (K, F, 3) in the heading frame and contacts (K, F) at `phase` (K,)."""
  nominal = dog.limbs.forward_kinematics(dog.nominal_pose())  # (F, 3), under the hips
  stride = SPEED * PERIOD
  positions = np.zeros(phase.shape + (len(dog.feet), 3))
  contacts = np.zeros(phase.shape + (len(dog.feet),), dtype=bool)
  for k, foot in enumerate(dog.feet):
    pair = foot.split("_")[0]
    u = (phase - TOUCHDOWN[pair]) % 1.0  # phase since touchdown
    middle_x = nominal[k, 0] + (INSET if pair == "hind" else -INSET)
    down = u < DUTY
    # In stance the foot stays put while the body passes over it (the heading frame moves
    # with the body); in swing it covers the stride plus the body's travel meanwhile.
    stance_x = middle_x - SPEED * (u - DUTY / 2) * PERIOD
    s = np.clip((u - DUTY) / (1.0 - DUTY), 0.0, 1.0)
    liftoff_x = middle_x - SPEED * (DUTY / 2) * PERIOD
    swing_x = liftoff_x + stride * minimum_jerk(s) - SPEED * (u - DUTY) * PERIOD
    positions[:, k, 0] = np.where(down, stance_x, swing_x)
    positions[:, k, 1] = nominal[k, 1]
    lift = np.where(down, 0.0, SWING_HEIGHT * 16.0 * s**2 * (1.0 - s) ** 2)
    positions[:, k, 2] = dog.foot_radius + lift
    contacts[:, k] = down
  return positions, contacts


def derivative(values, step):
  """Periodic central difference of a tabulated cycle, per second."""
  return (np.roll(values, -1, axis=0) - np.roll(values, 1, axis=0)) / (2.0 * step)


class BoundCycle:
  """The bound at any phase, balanced: the root moves and turns against the swinging legs
  (`tmt_dmc.motions.balance`) so that the whole body's centre of mass, not the torso,
  keeps the planned arc in each flight, and the body's angular momentum stays constant
  through it. Unbalanced, the flights ask the air for a fifth of the weight and a pitch
  moment (`python -m tmt_dmc.motions.feasibility --motions=bound.npz` measures it)."""

  def __init__(self, balanced=True, samples=600):
    self.character = characters.get("quadruped")
    self.period = PERIOD
    self.com = motions.balance.CentreOfMassBalance()
    self.pitch = motions.balance.PitchBalance()
    if balanced:
      # The corrections depend on each other through the pose: the centre of mass first,
      # then the pitch, then the centre of mass again at that pitch.
      self.com.fit(self.character.name, self.joint_angles, self.root_pitch, samples=samples)
      self.pitch.fit(self, samples=samples)
      self.com.fit(self.character.name, self.joint_angles, self.root_pitch, samples=samples)

  def foot_contacts(self, phase):
    return feet(np.atleast_1d(phase), self.character)[1]

  def root_pitch(self, phase):
    return body(np.asarray(phase))[1] + self.pitch(phase)[..., 0]

  def root_offset(self, phase):
    """(K, 3) the root from the planned ground point: the correction, and the height."""
    height = body(np.asarray(phase))[0]
    return np.stack([np.zeros_like(height), np.zeros_like(height), height], -1) - self.com(phase)

  def joint_angles(self, phase):
    phase = np.atleast_1d(phase)
    positions, _ = feet(phase, self.character)
    # Into the torso frame for the inverse kinematics: about the root, turned by -pitch.
    relative = positions - self.root_offset(phase)[:, None]
    pitch = self.root_pitch(phase)
    cos, sin = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    torso = relative.copy()
    torso[..., 0] = cos * relative[..., 0] - sin * relative[..., 2]
    torso[..., 2] = sin * relative[..., 0] + cos * relative[..., 2]
    return self.character.limbs.inverse_kinematics(torso)


def bound_arrays(samples=SAMPLES, balanced=True):
  """One bound cycle in the clip format (`tmt_dmc.motions.clip`)."""
  cycle = BoundCycle(balanced)
  phase = np.arange(samples) / samples
  root = cycle.root_offset(phase)
  pitch = cycle.root_pitch(phase)
  positions, contacts = feet(phase, cycle.character)
  # The heading frame follows the root's ground point, which the correction moves.
  positions[..., :2] -= root[:, None, :2]
  angles = cycle.joint_angles(phase)
  step = PERIOD / samples
  zeros = np.zeros(samples)
  velocity = derivative(root, step) + np.array([SPEED, 0.0, 0.0])
  return {
    "phase": phase,
    "joint_angles": angles,
    "joint_velocities": derivative(angles, step),
    "root_height": root[:, 2],
    # Pitch about the torso's y axis: the quaternion (cos p/2, 0, sin p/2, 0).
    "root_orientation": np.stack([np.cos(pitch / 2), zeros, np.sin(pitch / 2), zeros], -1),
    "root_velocity": velocity,
    "root_angular_velocity": np.stack([zeros, derivative(pitch, step), zeros], -1),
    "foot_positions": positions,
    "foot_contacts": contacts,
    "name": np.array(NAME),
    "period": np.array(PERIOD),
    "format_version": np.array(motions.FORMAT_VERSION),
    "character": np.array(cycle.character.name),
  }


def write_bound_clip(path, balanced=True):
  """Writes the bound's clip to `path`, validated as `motions.load_clip` will read it."""
  motion = motions.motion_from_arrays(bound_arrays(balanced=balanced), path)
  motions.save_clip(motion, path)
  return motion


def main(argv):
  del argv
  write_bound_clip(FLAGS.out)
  name = motions.register(NAME, FLAGS.out)  # what every --motion or --vocab of it does
  motion = motions.get(name)
  contacts = motion.foot_contacts(np.arange(1000) / 1000)
  print(
    f"wrote {FLAGS.out}: {name}, {motion.period} s a cycle at {motion.speed:.2f} m/s, "
    f"duty {contacts.mean():.2f}, flight {(~contacts.any(axis=1)).mean():.2f}"
  )
  print(f"train its template: python -m tmt_dmc.templates.train --motion={FLAGS.out} ...")


if __name__ == "__main__":
  FLAGS = flags.FLAGS
  flags.DEFINE_string("out", "bound.npz", "The clip file to write.")
  app.run(main)
