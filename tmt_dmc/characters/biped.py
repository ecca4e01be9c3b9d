"""The humanoid biped as a `Character`: the second walker, built from its own walker module."""

from tmt_dmc.characters.biped_legs import SixJointLegs
from tmt_dmc.characters.character import Character, register
from tmt_dmc.walkers import biped as _walker


def _leg_slices():
  start = {side: _walker.JOINT_NAMES.index(f"{side}_hip_yaw") for side in _walker.SIDES}
  return tuple((start[side], start[side] + 6) for side in _walker.SIDES)


LIMBS = SixJointLegs(
  names=_walker.FEET,
  hip_offsets=tuple(_walker.HIP_OFFSETS[side] for side in _walker.SIDES),
  thigh_length=_walker.THIGH_LENGTH,
  shin_length=_walker.SHIN_LENGTH,
  foot_centre=_walker.FOOT_CENTRE,
  joint_slices=_leg_slices(),
  nominal=_walker.STAND_JOINTS,
)

BIPED = register(
  Character(
    name="biped",
    walker_factory=_walker.Biped,
    joint_names=_walker.JOINT_NAMES,
    feet=_walker.FEET,
    foot_geoms=_walker.FEET,
    nominal_joints=tuple(float(angle) for angle in _walker.STAND_JOINTS),
    standing_height=_walker.STAND_HEIGHT,
    # The body's longest extent: its height standing straight.
    body_length=_walker.HEIGHT,
    # A flat sole's centre stands its half height above the ground.
    foot_radius=_walker.FOOT_HALF_SIZE[2],
    limbs=LIMBS,
    foot_touch_sensors=_walker.FOOT_TOUCH_SENSORS,
    fall_touch_sensors=_walker.FALL_TOUCH_SENSORS,
    actuator_force_sensors=_walker.ACTUATOR_FORCE_SENSORS,
    # The pelvis stands 0.90 m high and runs no lower than 0.78 m: below 0.5 m it has fallen.
    min_torso_height=0.5,
    mirror_feet=(("left_foot", "right_foot"),),
  )
)
