"""Analytic forward and inverse kinematics of the quadruped's legs, vectorized.

Each leg is a 3-DoF chain (see `tmt_dmc/walkers/assets/quadruped.xml`):

- the abduction joint, about the torso's x axis, sits at `HIP_OFFSETS[leg]`;
- the thigh frame is `ABDUCTION_OFFSET` outboard of it (+y for left legs, -y for right);
- hip flexion and the knee both turn about the thigh frame's y axis; at zero angles the
  leg hangs straight down, positive hip flexion swings the foot backwards and the knee is
  negative when bent (the knee points backwards);
- the foot sphere's centre is `CALF_LENGTH` below the knee.

All positions are foot-sphere centres in the torso (root body) frame, in metres. Every
function takes arrays with any leading batch shape.
"""

import numpy as np

from tmt_dmc.walkers.quadruped import (
  ABDUCTION_OFFSET,
  CALF_LENGTH,
  HIP_OFFSETS,
  LEGS,
  THIGH_LENGTH,
)

# Targets this far past the geometric reach are clamped rather than refused, so that
# rounding at full extension does not raise.
_REACH_TOLERANCE = 1e-9


def _side(leg):
  """+1 for left legs, -1 for right legs: the sign of the thigh's lateral offset."""
  if leg not in HIP_OFFSETS:
    raise ValueError(f"unknown leg {leg!r}; expected one of {LEGS}")
  return 1.0 if leg.endswith("left") else -1.0


def leg_fk(leg, angles):
  """Foot centre (..., 3) in the torso frame from (..., 3) (abduction, hip, knee) angles."""
  side = _side(leg)
  angles = np.asarray(angles, dtype=np.float64)
  if angles.shape[-1:] != (3,):
    raise ValueError(f"{leg}: angles must have shape (..., 3); got {angles.shape}")
  abduction, hip, knee = np.moveaxis(angles, -1, 0)
  # The foot in the thigh frame: the sagittal 2-link chain.
  sagittal_x = -THIGH_LENGTH * np.sin(hip) - CALF_LENGTH * np.sin(hip + knee)
  sagittal_z = -THIGH_LENGTH * np.cos(hip) - CALF_LENGTH * np.cos(hip + knee)
  lateral = side * ABDUCTION_OFFSET
  cos, sin = np.cos(abduction), np.sin(abduction)
  offset = np.asarray(HIP_OFFSETS[leg], dtype=np.float64)
  return np.stack(
    [
      offset[0] + sagittal_x,
      offset[1] + lateral * cos - sagittal_z * sin,
      offset[2] + lateral * sin + sagittal_z * cos,
    ],
    axis=-1,
  )


def leg_ik(leg, foot_position):
  """(abduction, hip, knee) angles (..., 3) that put the foot centre at `foot_position`.

  Args:
    leg: one of `LEGS`.
    foot_position: (..., 3) foot-centre targets in the torso frame.

  Returns:
    (..., 3) joint angles, on the branch with the foot below the thigh's abduction axis
    and the knee bent backwards (knee <= 0). Joint ranges are not enforced here.

  Raises:
    ValueError: naming the leg and the reach, when any target is out of reach.
  """
  side = _side(leg)
  foot_position = np.asarray(foot_position, dtype=np.float64)
  if foot_position.shape[-1:] != (3,):
    raise ValueError(f"{leg}: foot positions must have shape (..., 3); got {foot_position.shape}")
  if not np.all(np.isfinite(foot_position)):
    raise ValueError(f"{leg}: foot positions must be finite")
  relative = foot_position - np.asarray(HIP_OFFSETS[leg], dtype=np.float64)
  x, y, z = np.moveaxis(relative, -1, 0)
  # Abduction: in the y-z plane the foot is the thigh's lateral offset plus the sagittal
  # chain's (negative) z, rotated by the abduction angle.
  planar_squared = y**2 + z**2 - ABDUCTION_OFFSET**2
  if np.any(planar_squared < -_REACH_TOLERANCE):
    worst = float(np.sqrt(np.min(y**2 + z**2)))
    raise ValueError(
      f"{leg}: a foot target lies {worst:.4f} m from the abduction axis, inside the "
      f"thigh's {ABDUCTION_OFFSET} m lateral offset; it is out of reach"
    )
  sagittal_z = -np.sqrt(np.maximum(planar_squared, 0.0))
  abduction = np.arctan2(z, y) - np.arctan2(sagittal_z, side * ABDUCTION_OFFSET)
  abduction = (abduction + np.pi) % (2.0 * np.pi) - np.pi
  # Knee: the law of cosines on the hip-to-foot distance in the leg's plane.
  reach = np.sqrt(x**2 + sagittal_z**2)
  longest = THIGH_LENGTH + CALF_LENGTH
  shortest = abs(THIGH_LENGTH - CALF_LENGTH)
  out_of_reach = (reach > longest + _REACH_TOLERANCE) | (reach < shortest - _REACH_TOLERANCE)
  if np.any(out_of_reach):
    worst = float(np.max(reach[out_of_reach])) if np.ndim(reach) else float(reach)
    raise ValueError(
      f"{leg}: a foot target is {worst:.4f} m from the hip in the leg's plane; the leg "
      f"reaches {shortest:.3f} to {longest:.3f} m"
    )
  cos_knee = (reach**2 - THIGH_LENGTH**2 - CALF_LENGTH**2) / (2.0 * THIGH_LENGTH * CALF_LENGTH)
  knee = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
  # Hip: the chain's direction minus the knee's deflection of the foot from the thigh.
  along = THIGH_LENGTH + CALF_LENGTH * np.cos(knee)
  across = CALF_LENGTH * np.sin(knee)
  hip = np.arctan2(-x, -sagittal_z) - np.arctan2(across, along)
  return np.stack([abduction, hip, knee], axis=-1)


def forward_kinematics(joint_angles):
  """Foot centres (..., 4, 3) in the torso frame from (..., 12) angles in `JOINT_NAMES` order."""
  joint_angles = np.asarray(joint_angles, dtype=np.float64)
  if joint_angles.shape[-1:] != (12,):
    raise ValueError(f"joint angles must have shape (..., 12); got {joint_angles.shape}")
  return np.stack(
    [leg_fk(leg, joint_angles[..., 3 * i : 3 * i + 3]) for i, leg in enumerate(LEGS)], axis=-2
  )


def inverse_kinematics(foot_positions):
  """(..., 12) angles in `JOINT_NAMES` order from (..., 4, 3) torso-frame foot centres."""
  foot_positions = np.asarray(foot_positions, dtype=np.float64)
  if foot_positions.shape[-2:] != (4, 3):
    raise ValueError(f"foot positions must have shape (..., 4, 3); got {foot_positions.shape}")
  return np.concatenate(
    [leg_ik(leg, foot_positions[..., i, :]) for i, leg in enumerate(LEGS)], axis=-1
  )
