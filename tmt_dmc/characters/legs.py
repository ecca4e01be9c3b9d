"""Analytic forward and inverse kinematics of three-joint legs, vectorized.

Each leg is a 3-DoF chain (the quadruped's, `tmt_dmc/walkers/assets/quadruped.xml`):

- the abduction joint, about the torso's x axis, sits at the leg's hip offset;
- the thigh frame is `abduction_offset` outboard of it (+y for left legs, -y for right);
- the hip joint (flexion, about y) sits at the thigh frame's origin;
- the knee (about y) is `thigh_length` below the hip along the thigh;
- the foot sphere's centre is `calf_length` below the knee.

At zero angles the leg hangs straight down. Positive hip flexion swings the foot
backwards; the knee is negative when bent (knees point backwards).
"""

import dataclasses

import numpy as np

# Targets this far past the geometric reach are clamped rather than refused, so that
# rounding at full extension does not raise.
_REACH_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class ThreeJointLegs:
  """Limb geometry for IK: legs of (abduction, hip, knee), three joints each in order.

  Attributes:
    names: the legs, in the order of their joints and feet (a leg ending in "left" has
      its thigh offset to +y, any other to -y).
    hip_offsets: per leg, (x, y, z) of the abduction axis in the torso frame, metres.
    abduction_offset: lateral distance from the abduction axis to the leg's plane.
    thigh_length: hip to knee.
    calf_length: knee to the foot sphere's centre.
  """

  names: tuple
  hip_offsets: tuple
  abduction_offset: float
  thigh_length: float
  calf_length: float

  def __post_init__(self):
    if len(self.hip_offsets) != len(self.names):
      raise ValueError(
        f"hip_offsets: one (x, y, z) per leg {self.names}; got {len(self.hip_offsets)}"
      )

  @property
  def joints_per_leg(self):
    return 3

  def _leg(self, leg):
    """(index, side): +1 for left legs, -1 for right legs (the thigh's lateral offset)."""
    if leg not in self.names:
      raise ValueError(f"unknown leg {leg!r}; expected one of {self.names}")
    return self.names.index(leg), (1.0 if leg.endswith("left") else -1.0)

  def leg_fk(self, leg, angles):
    """Foot centre (..., 3) in the torso frame from (..., 3) (abduction, hip, knee) angles."""
    index, side = self._leg(leg)
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1:] != (3,):
      raise ValueError(f"{leg}: angles must have shape (..., 3); got {angles.shape}")
    thigh, calf = self.thigh_length, self.calf_length
    abduction, hip, knee = np.moveaxis(angles, -1, 0)
    # The foot in the thigh frame: the sagittal 2-link chain.
    sagittal_x = -thigh * np.sin(hip) - calf * np.sin(hip + knee)
    sagittal_z = -thigh * np.cos(hip) - calf * np.cos(hip + knee)
    lateral = side * self.abduction_offset
    cos, sin = np.cos(abduction), np.sin(abduction)
    offset = np.asarray(self.hip_offsets[index], dtype=np.float64)
    return np.stack(
      [
        offset[0] + sagittal_x,
        offset[1] + lateral * cos - sagittal_z * sin,
        offset[2] + lateral * sin + sagittal_z * cos,
      ],
      axis=-1,
    )

  def leg_ik(self, leg, foot_position):
    """(abduction, hip, knee) angles (..., 3) that put the foot centre at `foot_position`.

    Returns the branch with the foot below the thigh's abduction axis and the knee bent
    backwards (knee <= 0). Joint ranges are not enforced here.

    Raises:
      ValueError: naming the leg and the reach, when any target is out of reach.
    """
    index, side = self._leg(leg)
    foot_position = np.asarray(foot_position, dtype=np.float64)
    if foot_position.shape[-1:] != (3,):
      raise ValueError(f"{leg}: foot positions must have shape (..., 3); got {foot_position.shape}")
    if not np.all(np.isfinite(foot_position)):
      raise ValueError(f"{leg}: foot positions must be finite")
    relative = foot_position - np.asarray(self.hip_offsets[index], dtype=np.float64)
    x, y, z = np.moveaxis(relative, -1, 0)
    offset = self.abduction_offset
    # Abduction: in the y-z plane the foot is the thigh's lateral offset plus the sagittal
    # chain's (negative) z, rotated by the abduction angle.
    planar_squared = y**2 + z**2 - offset**2
    if np.any(planar_squared < -_REACH_TOLERANCE):
      worst = float(np.sqrt(np.min(y**2 + z**2)))
      raise ValueError(
        f"{leg}: a foot target lies {worst:.4f} m from the abduction axis, inside the "
        f"thigh's {offset} m lateral offset; it is out of reach"
      )
    sagittal_z = -np.sqrt(np.maximum(planar_squared, 0.0))
    abduction = np.arctan2(z, y) - np.arctan2(sagittal_z, side * offset)
    abduction = (abduction + np.pi) % (2.0 * np.pi) - np.pi
    knee, hip = self._sagittal_ik(leg, x, sagittal_z)
    return np.stack([abduction, hip, knee], axis=-1)

  def _sagittal_ik(self, leg, x, sagittal_z):
    # Knee: the law of cosines on the hip-to-foot distance in the leg's plane.
    thigh, calf = self.thigh_length, self.calf_length
    reach = np.sqrt(x**2 + sagittal_z**2)
    longest = thigh + calf
    shortest = abs(thigh - calf)
    out_of_reach = (reach > longest + _REACH_TOLERANCE) | (reach < shortest - _REACH_TOLERANCE)
    if np.any(out_of_reach):
      worst = float(np.max(reach[out_of_reach])) if np.ndim(reach) else float(reach)
      raise ValueError(
        f"{leg}: a foot target is {worst:.4f} m from the hip in the leg's plane; the leg "
        f"reaches {shortest:.3f} to {longest:.3f} m"
      )
    cos_knee = (reach**2 - thigh**2 - calf**2) / (2.0 * thigh * calf)
    knee = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
    # Hip: the chain's direction minus the knee's deflection of the foot from the thigh.
    along = thigh + calf * np.cos(knee)
    across = calf * np.sin(knee)
    hip = np.arctan2(-x, -sagittal_z) - np.arctan2(across, along)
    return knee, hip

  def forward_kinematics(self, joint_angles):
    """Foot centres (..., L, 3) in the torso frame from (..., 3L) angles, legs in order."""
    count = len(self.names)
    joint_angles = np.asarray(joint_angles, dtype=np.float64)
    if joint_angles.shape[-1:] != (3 * count,):
      raise ValueError(f"joint angles must have shape (..., {3 * count}); got {joint_angles.shape}")
    return np.stack(
      [self.leg_fk(leg, joint_angles[..., 3 * i : 3 * i + 3]) for i, leg in enumerate(self.names)],
      axis=-2,
    )

  def inverse_kinematics(self, foot_positions):
    """(..., 3L) angles, legs in order, from (..., L, 3) torso-frame foot centres."""
    count = len(self.names)
    foot_positions = np.asarray(foot_positions, dtype=np.float64)
    if foot_positions.shape[-2:] != (count, 3):
      raise ValueError(
        f"foot positions must have shape (..., {count}, 3); got {foot_positions.shape}"
      )
    return np.concatenate(
      [self.leg_ik(leg, foot_positions[..., i, :]) for i, leg in enumerate(self.names)], axis=-1
    )
