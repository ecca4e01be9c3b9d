"""Analytic forward and inverse kinematics of six-joint humanoid legs, vectorized.

Each leg (the biped's, `tmt_dmc/walkers/assets/biped.xml`) is the chain

- hip yaw (about z), roll (about x) and pitch (about y), their axes meeting at the hip
  joint centre, which sits at the leg's hip offset in the torso (pelvis) frame;
- the knee (about y), `thigh_length` below the hip along the thigh;
- the ankle pitch (about y) and roll (about x), meeting at the ankle, `shin_length`
  below the knee;
- the foot's reference point (the centre of its sole box), `foot_centre` from the ankle
  in the foot frame.

At zero angles the leg hangs straight and the foot is flat, pointing forward. Positive
pitch angles move the distal segment backwards (a bent knee is positive, like a human's).
The closed form is Kajita et al.'s ("Introduction to Humanoid Robotics", Springer 2014,
section 2.5): the hip's position seen from the ankle gives the knee, then the ankle's two
angles, then the hip's three from the remaining rotation.

Joints outside the legs (waist, arms) are passed through: `inverse_kinematics` fills them
from `nominal` (or from given angles), `forward_kinematics` ignores them.
"""

import dataclasses

import numpy as np

# Targets this far past the geometric reach are clamped rather than refused, so that
# rounding at full extension does not raise.
_REACH_TOLERANCE = 1e-9


def rotation_x(angle):
  """(..., 3, 3) rotations about x by `angle` (radians)."""
  cos, sin = np.cos(angle), np.sin(angle)
  one, zero = np.ones_like(cos), np.zeros_like(cos)
  return np.stack(
    [
      np.stack([one, zero, zero], -1),
      np.stack([zero, cos, -sin], -1),
      np.stack([zero, sin, cos], -1),
    ],
    -2,
  )


def rotation_y(angle):
  """(..., 3, 3) rotations about y by `angle` (radians)."""
  cos, sin = np.cos(angle), np.sin(angle)
  one, zero = np.ones_like(cos), np.zeros_like(cos)
  return np.stack(
    [
      np.stack([cos, zero, sin], -1),
      np.stack([zero, one, zero], -1),
      np.stack([-sin, zero, cos], -1),
    ],
    -2,
  )


def rotation_z(angle):
  """(..., 3, 3) rotations about z by `angle` (radians)."""
  cos, sin = np.cos(angle), np.sin(angle)
  one, zero = np.ones_like(cos), np.zeros_like(cos)
  return np.stack(
    [
      np.stack([cos, -sin, zero], -1),
      np.stack([sin, cos, zero], -1),
      np.stack([zero, zero, one], -1),
    ],
    -2,
  )


def _apply(rotation, vector):
  return np.einsum("...ij,...j->...i", rotation, vector)


@dataclasses.dataclass(frozen=True)
class SixJointLegs:
  """Limb geometry for IK: legs of (hip yaw, roll, pitch, knee, ankle pitch, roll).

  Attributes:
    names: the legs, in the order of the feet.
    hip_offsets: per leg, (x, y, z) of the hip joint centre in the torso frame, metres.
    thigh_length: hip joint centre to knee.
    shin_length: knee to ankle.
    foot_centre: (x, y, z) of the foot's reference point from the ankle, foot frame.
    joint_slices: per leg, the (start, stop) of its six joints in the full joint vector.
    nominal: the full joint vector's nominal angles (the non-leg joints' defaults).
  """

  names: tuple
  hip_offsets: tuple
  thigh_length: float
  shin_length: float
  foot_centre: tuple
  joint_slices: tuple
  nominal: tuple

  def __post_init__(self):
    for what in ("hip_offsets", "joint_slices"):
      if len(getattr(self, what)) != len(self.names):
        raise ValueError(f"{what}: one entry per leg {self.names}; got {len(getattr(self, what))}")
    for leg, (start, stop) in zip(self.names, self.joint_slices, strict=True):
      if stop - start != 6 or start < 0 or stop > len(self.nominal):
        raise ValueError(
          f"{leg}: joint_slices needs six joints inside the {len(self.nominal)}-joint "
          f"vector; got ({start}, {stop})"
        )

  @property
  def joints_per_leg(self):
    return 6

  @property
  def num_joints(self):
    return len(self.nominal)

  def _index(self, leg):
    if leg not in self.names:
      raise ValueError(f"unknown leg {leg!r}; expected one of {self.names}")
    return self.names.index(leg)

  def leg_fk(self, leg, angles):
    """(position (..., 3), rotation (..., 3, 3)) of the foot in the torso frame.

    Args:
      leg: one of `names`.
      angles: (..., 6) hip yaw, roll, pitch, knee, ankle pitch, roll.
    """
    index = self._index(leg)
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1:] != (6,):
      raise ValueError(f"{leg}: angles must have shape (..., 6); got {angles.shape}")
    yaw, roll, pitch, knee, ankle_pitch, ankle_roll = np.moveaxis(angles, -1, 0)
    hip = rotation_z(yaw) @ rotation_x(roll) @ rotation_y(pitch)
    shin = hip @ rotation_y(knee)
    foot = shin @ rotation_y(ankle_pitch) @ rotation_x(ankle_roll)
    down = np.array([0.0, 0.0, -1.0])
    ankle = _apply(hip, self.thigh_length * down) + _apply(shin, self.shin_length * down)
    centre = ankle + _apply(foot, np.asarray(self.foot_centre, dtype=np.float64))
    return np.asarray(self.hip_offsets[index], dtype=np.float64) + centre, foot

  def leg_ik(self, leg, foot_position, foot_rotation=None):
    """(..., 6) joint angles that put the foot's reference point at `foot_position`.

    Args:
      leg: one of `names`.
      foot_position: (..., 3) in the torso frame.
      foot_rotation: optional (..., 3, 3) foot orientation in the torso frame; the
        default keeps the foot parallel to the torso's axes (flat under an upright torso).

    Returns the branch with the knee bent forwards (knee >= 0) and the hip above the
    ankle in the foot's frame. Joint ranges are not enforced here.

    Raises:
      ValueError: naming the leg and the reach, when any target is out of reach.
    """
    index = self._index(leg)
    foot_position = np.asarray(foot_position, dtype=np.float64)
    if foot_position.shape[-1:] != (3,):
      raise ValueError(f"{leg}: foot positions must have shape (..., 3); got {foot_position.shape}")
    if not np.all(np.isfinite(foot_position)):
      raise ValueError(f"{leg}: foot positions must be finite")
    if foot_rotation is None:
      foot_rotation = np.broadcast_to(np.eye(3), foot_position.shape[:-1] + (3, 3))
    foot_rotation = np.asarray(foot_rotation, dtype=np.float64)
    ankle = foot_position - _apply(foot_rotation, np.asarray(self.foot_centre, dtype=np.float64))
    hip = np.asarray(self.hip_offsets[index], dtype=np.float64)
    # The hip seen from the ankle, in the foot's frame.
    to_hip = np.einsum("...ji,...j->...i", foot_rotation, hip - ankle)
    x, y, z = np.moveaxis(to_hip, -1, 0)
    knee = self._knee(leg, np.linalg.norm(to_hip, axis=-1))
    ankle_roll = np.arctan2(y, z)
    # In the shin's sagittal plane the hip sits at (-T sin k, T cos k + S) from the ankle;
    # the ankle pitch turns that direction onto the one observed.
    thigh, shin = self.thigh_length, self.shin_length
    planar = np.arctan2(-thigh * np.sin(knee), thigh * np.cos(knee) + shin)
    ankle_pitch = planar - np.arctan2(x, np.sqrt(y**2 + z**2))
    # What remains of the foot's rotation is the hip's: Rz(yaw) Rx(roll) Ry(pitch).
    hip_rotation = foot_rotation @ rotation_x(-ankle_roll) @ rotation_y(-(knee + ankle_pitch))
    roll = np.arcsin(np.clip(hip_rotation[..., 2, 1], -1.0, 1.0))
    yaw = np.arctan2(-hip_rotation[..., 0, 1], hip_rotation[..., 1, 1])
    pitch = np.arctan2(-hip_rotation[..., 2, 0], hip_rotation[..., 2, 2])
    return np.stack([yaw, roll, pitch, knee, ankle_pitch, ankle_roll], axis=-1)

  def _knee(self, leg, reach):
    # The law of cosines on the hip-to-ankle distance.
    thigh, shin = self.thigh_length, self.shin_length
    longest, shortest = thigh + shin, abs(thigh - shin)
    out_of_reach = (reach > longest + _REACH_TOLERANCE) | (reach < shortest - _REACH_TOLERANCE)
    if np.any(out_of_reach):
      worst = float(np.max(reach[out_of_reach])) if np.ndim(reach) else float(reach)
      raise ValueError(
        f"{leg}: a foot target puts the ankle {worst:.4f} m from the hip; the leg "
        f"reaches {shortest:.3f} to {longest:.3f} m"
      )
    cos_knee = (reach**2 - thigh**2 - shin**2) / (2.0 * thigh * shin)
    return np.arccos(np.clip(cos_knee, -1.0, 1.0))

  def forward_kinematics(self, joint_angles):
    """Foot reference points (..., L, 3) in the torso frame from (..., J) joint angles."""
    joint_angles = self._check_joints(joint_angles)
    return np.stack(
      [
        self.leg_fk(leg, joint_angles[..., start:stop])[0]
        for leg, (start, stop) in zip(self.names, self.joint_slices, strict=True)
      ],
      axis=-2,
    )

  def foot_rotations(self, joint_angles):
    """Foot orientations (..., L, 3, 3) in the torso frame from (..., J) joint angles."""
    joint_angles = self._check_joints(joint_angles)
    return np.stack(
      [
        self.leg_fk(leg, joint_angles[..., start:stop])[1]
        for leg, (start, stop) in zip(self.names, self.joint_slices, strict=True)
      ],
      axis=-3,
    )

  def inverse_kinematics(self, foot_positions, foot_rotations=None, other_joints=None):
    """(..., J) joint angles from (..., L, 3) torso-frame foot reference points.

    Args:
      foot_positions: (..., L, 3), legs in `names` order.
      foot_rotations: optional (..., L, 3, 3) foot orientations in the torso frame
        (default: parallel to the torso).
      other_joints: optional (..., J) angles for the joints outside the legs (default:
        `nominal`); their leg entries are overwritten.
    """
    count = len(self.names)
    foot_positions = np.asarray(foot_positions, dtype=np.float64)
    if foot_positions.shape[-2:] != (count, 3):
      raise ValueError(
        f"foot positions must have shape (..., {count}, 3); got {foot_positions.shape}"
      )
    batch = foot_positions.shape[:-2]
    if other_joints is None:
      out = np.broadcast_to(np.asarray(self.nominal, dtype=np.float64), batch + (self.num_joints,))
    else:
      out = np.broadcast_to(self._check_joints(other_joints), batch + (self.num_joints,))
    out = out.copy()
    for i, (leg, (start, stop)) in enumerate(zip(self.names, self.joint_slices, strict=True)):
      rotation = None if foot_rotations is None else np.asarray(foot_rotations)[..., i, :, :]
      out[..., start:stop] = self.leg_ik(leg, foot_positions[..., i, :], rotation)
    return out

  def _check_joints(self, joint_angles):
    joint_angles = np.asarray(joint_angles, dtype=np.float64)
    if joint_angles.shape[-1:] != (self.num_joints,):
      raise ValueError(
        f"joint angles must have shape (..., {self.num_joints}); got {joint_angles.shape}"
      )
    return joint_angles
