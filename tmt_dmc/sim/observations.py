"""The walker's observation vector and its pieces, vectorized over worlds.

Shared by the batched environment and the Composer imitation task, so both runners
feed a policy the same numbers for the same physics state.
"""

import dataclasses
import functools

import numpy as np

from tmt_dmc import characters


@dataclasses.dataclass(frozen=True)
class Layout:
  """Where each piece sits in a character's observation vector.

  Attributes:
    pieces: (name, size) in the order they are concatenated.
    size: the vector's length.
    slices: name -> slice.
  """

  pieces: tuple
  size: int
  slices: dict


@functools.cache
def _layout(num_joints, num_feet):
  pieces = (
    ("joint_angles", num_joints),
    ("joint_velocities", num_joints),
    ("torso_height", 1),
    ("gravity", 3),  # the world's -z axis seen in the torso frame
    ("torso_velocity", 3),  # linear, torso frame
    ("torso_angular_velocity", 3),  # torso frame
    ("foot_contacts", num_feet),
    ("previous_action", num_joints),
    ("phase", 2),  # sin and cos of 2*pi*phase
    ("directive", 2),  # target forward speed (m/s) and turning rate (rad/s)
  )
  slices, start = {}, 0
  for name, size in pieces:
    slices[name] = slice(start, start + size)
    start += size
  return Layout(pieces, start, slices)


def layout(character=characters.DEFAULT):
  """The observation `Layout` of `character` (a name or a `Character`)."""
  character = characters.get(character)
  return _layout(character.num_joints, character.num_feet)


# The default character's (the quadruped's) layout, for code that runs only the dog.
LAYOUT = layout().pieces
SIZE = layout().size
SLICES = layout().slices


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
  """The observation vector, shape (num_worlds, layout size), float32.

  The layout follows the joint and foot counts of the arrays given (`layout`).

  Args:
    root_qpos: (N, 7) free-joint position and quaternion.
    root_qvel: (N, 6) free-joint velocity: linear in the world frame, angular in the
      body frame (MuJoCo's convention for free joints).
    joint_qpos, joint_qvel: (N, J).
    foot_touch: (N, F) touch sensor readings.
    previous_action: (N, J).
    phase: (N,) in [0, 1).
    directive: (N, 2).
  """
  quat = root_qpos[:, 3:7]
  num_worlds = root_qpos.shape[0]
  pieces = _layout(joint_qpos.shape[-1], foot_touch.shape[-1])
  SLICES = pieces.slices  # noqa: N806 - the module's name for the same thing
  out = np.empty((num_worlds, pieces.size), dtype=np.float32)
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
