"""The Go1-class dog as a `Character`: the first walker, built from its own walker module."""

from tmt_dmc.characters.character import Character, register
from tmt_dmc.characters.legs import ThreeJointLegs
from tmt_dmc.walkers import quadruped as _walker

QUADRUPED = register(
  Character(
    name="quadruped",
    walker_factory=_walker.Quadruped,
    joint_names=_walker.JOINT_NAMES,
    feet=_walker.LEGS,
    foot_geoms=tuple(f"{leg}_foot" for leg in _walker.LEGS),
    nominal_joints=tuple(_walker.STAND_JOINTS) * len(_walker.LEGS),
    standing_height=_walker.STAND_HEIGHT,
    body_length=_walker.BODY_LENGTH,
    foot_radius=_walker.FOOT_RADIUS,
    limbs=ThreeJointLegs(
      names=_walker.LEGS,
      hip_offsets=tuple(_walker.HIP_OFFSETS[leg] for leg in _walker.LEGS),
      abduction_offset=_walker.ABDUCTION_OFFSET,
      thigh_length=_walker.THIGH_LENGTH,
      calf_length=_walker.CALF_LENGTH,
    ),
    foot_touch_sensors=_walker.FOOT_TOUCH_SENSORS,
    fall_touch_sensors=_walker.FALL_TOUCH_SENSORS,
    actuator_force_sensors=_walker.ACTUATOR_FORCE_SENSORS,
    min_torso_height=0.12,
    mirror_feet=(("front_left", "front_right"), ("hind_left", "hind_right")),
  )
)
