"""`Character`: everything the pipeline needs to know about one walker, as one value.

Motions, the batched engine, templates, tensors, the unified controller and the tasks
read a walker's joints, feet, pose, limb geometry and sensors from its `Character`, never
from a walker module's constants, so a second walker passes through the same code.
Characters are registered by name (`register`, `get`, `names`); checkpoints, tensors
and clips record the name of theirs.
"""

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class Character:
  """One walker: its Composer entity, joints, feet, nominal pose and limb geometry.

  Attributes:
    name: the registry name, recorded in clips, checkpoints and tensors.
    walker_factory: builds the Composer walker (a `legacy_base.Walker`); called with the
      walker's keyword arguments (`name`, `initializer`, ...).
    joint_names: actuated joints, in the order of actions, observations and clips (the
      MJCF names without the model prefix; actuators follow the same order).
    feet: end effectors in the order of contacts and foot positions.
    foot_geoms: the MJCF geom of each foot, in `feet` order.
    nominal_joints: the standing pose, one angle per joint (radians).
    standing_height: torso height above flat ground in the nominal pose, metres.
    body_length: nose to tail (or the body's longest extent), metres; tasks scale by it.
    foot_radius: the foot sphere's radius; a foot in stance has its centre this high.
    limbs: the limb geometry for inverse kinematics (e.g. `legs.ThreeJointLegs`), with
      `forward_kinematics(joint_angles)` and `inverse_kinematics(foot_positions)`.
    foot_touch_sensors: one touch sensor per foot, in `feet` order.
    fall_touch_sensors: touch sensors whose contact means a fall.
    actuator_force_sensors: one actuator-force sensor per joint, in joint order.
    min_torso_height: the torso below this height counts as a fall.
    mirror_feet: (left, right) pairs of mirrored feet, for symmetry measures.
  """

  name: str
  walker_factory: Callable
  joint_names: tuple
  feet: tuple
  foot_geoms: tuple
  nominal_joints: tuple
  standing_height: float
  body_length: float
  foot_radius: float
  limbs: object
  foot_touch_sensors: tuple
  fall_touch_sensors: tuple
  actuator_force_sensors: tuple
  min_torso_height: float
  mirror_feet: tuple = ()

  def __post_init__(self):
    if len(self.nominal_joints) != len(self.joint_names):
      raise ValueError(
        f"character {self.name!r}: nominal_joints has {len(self.nominal_joints)} angles for "
        f"{len(self.joint_names)} joints"
      )
    for what in ("foot_geoms", "foot_touch_sensors"):
      if len(getattr(self, what)) != len(self.feet):
        raise ValueError(f"character {self.name!r}: {what} needs one entry per foot {self.feet}")
    if len(self.actuator_force_sensors) != len(self.joint_names):
      raise ValueError(f"character {self.name!r}: actuator_force_sensors needs one per joint")

  @property
  def num_joints(self):
    return len(self.joint_names)

  @property
  def num_feet(self):
    return len(self.feet)

  def walker(self, **kwargs):
    """A new Composer walker of this character."""
    return self.walker_factory(**kwargs)

  def nominal_pose(self):
    """The standing pose as a float64 array in joint order."""
    return np.asarray(self.nominal_joints, dtype=np.float64)

  def __repr__(self):
    return f"Character({self.name!r}, {self.num_joints} joints, feet {self.feet})"


_REGISTRY = {}


def register(character, overwrite=False):
  """Registers `character` under its name; returns it. A taken name needs `overwrite`."""
  if not isinstance(character, Character):
    raise TypeError(f"register takes a Character; got {type(character).__name__}")
  if character.name in _REGISTRY and not overwrite and _REGISTRY[character.name] is not character:
    raise ValueError(f"a character named {character.name!r} is registered already")
  _REGISTRY[character.name] = character
  return character


def get(name_or_character):
  """The registered character of that name (a `Character` passes through)."""
  if isinstance(name_or_character, Character):
    return name_or_character
  if name_or_character not in _REGISTRY:
    raise ValueError(
      f"unknown character {name_or_character!r}; registered: {', '.join(sorted(_REGISTRY))}"
    )
  return _REGISTRY[name_or_character]


def names():
  """The registered characters' names, in registration order."""
  return tuple(_REGISTRY)


def check_same(expected, found, where):
  """Raises ValueError unless `found` (a name, or None for "not recorded") is `expected`.

  Files written before characters were recorded are the quadruped's, the only walker
  then: None counts as "quadruped".
  """
  found = DEFAULT if found is None else found
  expected = get(expected).name
  if found != expected:
    raise ValueError(f"{where} is for character {found!r}, not {expected!r}")


DEFAULT = "quadruped"
