"""The DeepMimic-style imitation reward, vectorized over the batched worlds.

r = 0.45 pose + 0.05 joint velocity + 0.15 end effectors + 0.15 root + 0.2 directive,
each term exp(-k * squared error) in [0, 1] (Peng et al. 2018's form, with a control-
directive term as in CARL). Computed from qpos and qvel alone, so it is exact at the
state the world is in.
"""

import numpy as np

from tmt_dmc import characters
from tmt_dmc.sim import observations

WEIGHTS = {"pose": 0.45, "velocity": 0.05, "end_effector": 0.15, "root": 0.15, "directive": 0.2}
SCALES = {"pose": 2.0, "velocity": 0.1, "end_effector": 40.0, "root": 10.0, "directive": 2.0}
# The optional cycle-mean speed term (`EnvConfig(cycle_speed_weight=...)`): a
# steady 0.1 m/s off the directive keeps 0.78 of it, against 0.98 of the directive term.
SCALES["cycle_speed"] = 25.0
# The optional cycle-mean turning term (`EnvConfig(cycle_turn_weight=...)`): a steady
# 0.1 rad/s off the turning directive keeps 0.78 of it, 0.25 rad/s 0.21.
SCALES["cycle_turn"] = 25.0
# The optional stance-slip term (`EnvConfig(slip_weight=...)`): a stance foot sliding at
# 0.06 m/s (1.5 cm over a 0.25 s stance, the fidelity bar) keeps 0.84 of it, 0.1 m/s 0.61.
SCALES["slip"] = 50.0
# The optional smoothness term (`EnvConfig(smooth_weight=...)`): actions changing by 0.1
# (rms over the joints, of the [-1, 1] range) between control steps keep 0.78 of it.
SCALES["smooth"] = 25.0
# (m/s)^2 of vertical root velocity error weighs like this many m^2 of height error: a
# 1 m/s short takeoff costs the root term as much as 0.22 m of height.
VERTICAL_VELOCITY_WEIGHT = 0.05


def foot_positions_in_heading_frame(root_qpos, joint_qpos, character=characters.DEFAULT):
  """Foot centres (N, F, 3) relative to the root's ground point, in its heading frame."""
  quat = root_qpos[:, 3:7]
  yaw = observations.yaw_of(quat)
  local = characters.get(character).limbs.forward_kinematics(joint_qpos)  # (N, F, 3)
  feet = observations.quat_rotate(quat[:, None, :], local)  # world-aligned, from the torso
  cos, sin = np.cos(-yaw)[:, None], np.sin(-yaw)[:, None]
  x, y = feet[..., 0], feet[..., 1]
  out = np.stack([cos * x - sin * y, sin * x + cos * y, feet[..., 2] + root_qpos[:, 2:3]], -1)
  return out


def foot_positions_in_world(root_qpos, joint_qpos, character=characters.DEFAULT):
  """Foot centres (N, F, 3) in the world frame."""
  quat = root_qpos[:, 3:7]
  local = characters.get(character).limbs.forward_kinematics(joint_qpos)
  return observations.quat_rotate(quat[:, None, :], local) + root_qpos[:, None, :3]


def stance_slip_term(previous_feet, feet, stance, seconds):
  """(N,) exp(-k v^2), v^2 the mean squared horizontal speed of the feet in `stance` (N, F)
  between two positions (N, F, 3) `seconds` apart; 1 where no foot is in stance.

  The foot centre's speed: a rolling foot's centre moves too (by its radius times the roll),
  which the fidelity's contact-point slip does not count; at the dog's 2 cm feet that is
  a little of the bar."""
  step = (feet[..., :2] - previous_feet[..., :2]) / seconds
  squared = np.sum(step**2, axis=-1) * stance
  mean = squared.sum(axis=-1) / np.maximum(stance.sum(axis=-1), 1)
  return np.exp(-SCALES["slip"] * mean)


def action_smoothness_term(change):
  """(N,) exp(-k c^2), c^2 the mean over the joints of the squared change (N, J) of the
  actions since the last control step (a reset's worlds count from a zero action)."""
  return np.exp(-SCALES["smooth"] * np.mean(np.square(change), axis=-1))


def target_forward_speed(motion, phase, directive):
  """The forward speed a directive asks for at `phase`: the reference's own speed profile
  scaled to the directive's mean speed.

  A gait's speed is its mean over a cycle; within the cycle a jump brakes to a tenth of it
  in the crouch and flies at 1.6 times it. Rewarding the instantaneous speed against the
  mean would pay a template for flattening its leap (the first jump template learned
  exactly that: 1.3 m/s at any directive, 0.3 m between the forefeet's take-off and the
  hind feet's landing instead of the reference's 1.1 m).
  """
  return _target_speed(motion, motion.root_velocity(phase, directive[:, 0]), directive)


def _target_speed(motion, reference_velocity, directive):
  # The reference's velocity is that of the cycle the directive selects (a stride-scaled
  # motion's blend), whose mean speed is the directive's unless it lies outside the
  # tabulated strides.
  if motion.speed <= 0.0:
    return directive[:, 0]
  return reference_velocity[:, 0] * (directive[:, 0] / motion.mean_speed(directive[:, 0]))


def yaw_rate(quat, root_qvel):
  """(N,) turning rate about world z, rad/s, of roots with orientation `quat` (N, 4)."""
  return observations.quat_rotate(quat, root_qvel[:, 3:6])[:, 2]


def _directive_error(motion, reference_velocity, directive, quat, root_qvel):
  # Forward speed along the heading and turning rate about world z.
  forward_speed = observations.forward_speed(quat, root_qvel)
  target = _target_speed(motion, reference_velocity, directive)
  return (forward_speed - target) ** 2 + 0.25 * (yaw_rate(quat, root_qvel) - directive[:, 1]) ** 2


def directive_term(motion, phase, directive, root_qpos, root_qvel):
  """The directive term alone, (N,) in [0, 1]: the transition tensor's control reward."""
  reference_velocity = motion.root_velocity(phase, directive[:, 0])
  error = _directive_error(motion, reference_velocity, directive, root_qpos[:, 3:7], root_qvel)
  return np.exp(-SCALES["directive"] * error)


def imitation_terms(motion, phase, directive, root_qpos, root_qvel, joint_qpos, joint_qvel):
  """Each term of the reward, a dict of (N,) arrays in [0, 1].

  The reference is the cycle at the directive's speed (`motion`'s own stride unless it is a
  `StrideScaledMotion`).
  """
  quat = root_qpos[:, 3:7]
  speed = directive[:, 0]
  reference = motion.state(phase, speed)
  pose_error = np.sum((joint_qpos - reference["joint_angles"]) ** 2, axis=-1)
  velocity_error = np.sum((joint_qvel - reference["joint_velocities"]) ** 2, axis=-1)
  feet = foot_positions_in_heading_frame(root_qpos, joint_qpos, motion.character)
  feet_error = np.sum((feet - reference["foot_positions"]) ** 2, axis=(-1, -2))
  # Root: height, vertical velocity and the torso's tilt (gravity seen in the torso
  # frame) against the reference's. The vertical velocity pays for the push itself: a
  # jump that takes off weakly loses only centimetres of apex height, which the height
  # error barely sees.
  gravity = observations.quat_rotate_inverse(quat, np.array([0.0, 0.0, -1.0]))
  reference_gravity = observations.quat_rotate_inverse(
    reference["root_orientation"], np.array([0.0, 0.0, -1.0])
  )
  reference_velocity = reference["root_velocity"]
  root_error = (
    (root_qpos[:, 2] - reference["root_height"]) ** 2
    + VERTICAL_VELOCITY_WEIGHT * (root_qvel[:, 2] - reference_velocity[:, 2]) ** 2
    + np.sum((gravity - reference_gravity) ** 2, axis=-1)
  )
  directive_error = _directive_error(motion, reference_velocity, directive, quat, root_qvel)
  errors = {
    "pose": pose_error,
    "velocity": velocity_error,
    "end_effector": feet_error,
    "root": root_error,
    "directive": directive_error,
  }
  return {name: np.exp(-SCALES[name] * error) for name, error in errors.items()}


def contact_match(motion, phase, feet_down, speed=None):
  """(N,) fraction of the feet whose ground contact agrees with the reference's (at the
  directive's `speed`, for a stride family whose footfalls change with it)."""
  reference = motion.foot_contacts(phase, speed)
  return np.mean(np.asarray(feet_down, dtype=bool) == reference, axis=-1)


def imitation_reward(env):
  """The weighted imitation reward of every world of a `BatchedQuadrupedEnv`."""
  index, physics = env.index, env.physics
  qpos, qvel = physics.qpos, physics.qvel
  terms = imitation_terms(
    env.motion,
    env.phase,
    env.directive,
    qpos[:, index.root_qpos],
    qvel[:, index.root_qvel],
    qpos[:, index.joint_qpos],
    qvel[:, index.joint_qvel],
  )
  return sum(WEIGHTS[name] * value for name, value in terms.items())
