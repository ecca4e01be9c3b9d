"""The walker's observation vector and its pieces, vectorized over worlds.

Shared by the batched environment and the Composer imitation task, so both runners
feed a policy the same numbers for the same physics state.
"""

import numpy as np

# (name, size) in the order they are concatenated.
LAYOUT = (
  ("joint_angles", 12),
  ("joint_velocities", 12),
  ("torso_height", 1),
  ("gravity", 3),  # the world's -z axis seen in the torso frame
  ("torso_velocity", 3),  # linear, torso frame
  ("torso_angular_velocity", 3),  # torso frame
  ("foot_contacts", 4),
  ("previous_action", 12),
  ("phase", 2),  # sin and cos of 2*pi*phase
  ("directive", 2),  # target forward speed (m/s) and turning rate (rad/s)
)
SIZE = sum(size for _, size in LAYOUT)
SLICES = {}
_start = 0
for _name, _size in LAYOUT:
  SLICES[_name] = slice(_start, _start + _size)
  _start += _size


def _rotate(w, x, y, z, vec):
  # v + 2w (u x v) + 2 u x (u x v), written out: np.cross costs more than the math here.
  vx, vy, vz = vec[..., 0], vec[..., 1], vec[..., 2]
  tx = 2.0 * (y * vz - z * vy)
  ty = 2.0 * (z * vx - x * vz)
  tz = 2.0 * (x * vy - y * vx)
  return np.stack(
    [
      vx + w * tx + (y * tz - z * ty),
      vy + w * ty + (z * tx - x * tz),
      vz + w * tz + (x * ty - y * tx),
    ],
    axis=-1,
  )


def quat_rotate(quat, vec):
  """Rotates body-frame vectors `vec` (..., 3) into the world by quaternions (w, x, y, z)."""
  return _rotate(quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3], vec)


def quat_rotate_inverse(quat, vec):
  """Rotates world vectors `vec` (..., 3) into the frames of unit quaternions (w, x, y, z)."""
  return _rotate(quat[..., 0], -quat[..., 1], -quat[..., 2], -quat[..., 3], vec)


def yaw_of(quat):
  """Heading angle (rotation about world z) of quaternions (w, x, y, z)."""
  w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
  return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def forward_speed(quat, root_qvel):
  """Horizontal torso speed along the heading, m/s, from root orientations and velocities."""
  yaw = yaw_of(quat)
  return np.cos(yaw) * root_qvel[..., 0] + np.sin(yaw) * root_qvel[..., 1]


def observe(
  root_qpos, root_qvel, joint_qpos, joint_qvel, foot_touch, previous_action, phase, directive
):
  """The observation vector, shape (num_worlds, SIZE), float32.

  Args:
    root_qpos: (N, 7) free-joint position and quaternion.
    root_qvel: (N, 6) free-joint velocity: linear in the world frame, angular in the
      body frame (MuJoCo's convention for free joints).
    joint_qpos, joint_qvel: (N, 12).
    foot_touch: (N, 4) touch sensor readings.
    previous_action: (N, 12).
    phase: (N,) in [0, 1).
    directive: (N, 2).
  """
  quat = root_qpos[:, 3:7]
  num_worlds = root_qpos.shape[0]
  out = np.empty((num_worlds, SIZE), dtype=np.float32)
  down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (num_worlds, 3))
  out[:, SLICES["joint_angles"]] = joint_qpos
  out[:, SLICES["joint_velocities"]] = joint_qvel
  out[:, SLICES["torso_height"]] = root_qpos[:, 2:3]
  out[:, SLICES["gravity"]] = quat_rotate_inverse(quat, down)
  out[:, SLICES["torso_velocity"]] = quat_rotate_inverse(quat, root_qvel[:, :3])
  out[:, SLICES["torso_angular_velocity"]] = root_qvel[:, 3:6]
  out[:, SLICES["foot_contacts"]] = foot_touch > 0.0
  out[:, SLICES["previous_action"]] = previous_action
  angle = 2.0 * np.pi * np.asarray(phase)
  out[:, SLICES["phase"]] = np.stack([np.sin(angle), np.cos(angle)], axis=-1)
  out[:, SLICES["directive"]] = directive
  return out


def observe_batched(physics, index, previous_action, phase, directive):
  """`observe` for every world of a `BatchedPhysics` whose layout is `index`."""
  qpos, qvel = physics.qpos, physics.qvel
  return observe(
    qpos[:, index.root_qpos],
    qvel[:, index.root_qvel],
    qpos[:, index.joint_qpos],
    qvel[:, index.joint_qvel],
    physics.sensordata[:, index.foot_touch],
    previous_action,
    phase,
    directive,
  )
