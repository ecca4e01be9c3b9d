"""Forward and inverse kinematics of a character's legs (the quadruped's by default).

Thin functions over `Character.limbs` (`tmt_dmc.characters.legs.ThreeJointLegs` for the
dog): each takes an optional `character`, a registered name or a `Character`.
"""

from tmt_dmc import characters


def limbs(character=None):
  """The limb geometry of `character` (default: the quadruped)."""
  return characters.get(character or characters.DEFAULT).limbs


def leg_fk(leg, angles, character=None):
  """Foot centre (..., 3) in the torso frame from the leg's (..., 3) joint angles."""
  return limbs(character).leg_fk(leg, angles)


def leg_ik(leg, foot_position, character=None):
  """The leg's (..., 3) joint angles that put its foot centre at `foot_position`."""
  return limbs(character).leg_ik(leg, foot_position)


def forward_kinematics(joint_angles, character=None):
  """Foot centres (..., F, 3) in the torso frame from (..., J) angles in joint order."""
  return limbs(character).forward_kinematics(joint_angles)


def inverse_kinematics(foot_positions, character=None):
  """(..., J) angles in joint order from (..., F, 3) torso-frame foot centres."""
  return limbs(character).inverse_kinematics(foot_positions)
