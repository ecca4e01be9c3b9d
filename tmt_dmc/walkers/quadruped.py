"""A dog-like quadruped walker with Unitree Go1 proportions, for dm_control Composer.

The MJCF lives in `assets/quadruped.xml` (sources of every figure are cited there). The
walker follows `dm_control.locomotion.walkers.ant.Ant`: it subclasses
`legacy_base.Walker`, so it drops unchanged into dm_control's own arenas and tasks
(`corridors.GapsCorridor` with `RunThroughCorridor`, `floors.Floor` with `GoToTarget`).
"""

import os

import numpy as np
from dm_control import composer
from dm_control.locomotion.walkers import base

from tmt_dmc.walkers import base as walker_base

_XML_PATH = os.path.join(os.path.dirname(__file__), "assets", "quadruped.xml")

LEGS = ("front_left", "front_right", "hind_left", "hind_right")
LEG_JOINTS = ("abduction", "hip", "knee")
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEGS for joint in LEG_JOINTS)

# Leg geometry, in metres, read by the motions' inverse kinematics. These must equal
# the MJCF above; tests/test_walker.py checks them against the compiled model.
HIP_OFFSETS = {
  "front_left": (0.1881, 0.04675, 0.0),
  "front_right": (0.1881, -0.04675, 0.0),
  "hind_left": (-0.1881, 0.04675, 0.0),
  "hind_right": (-0.1881, -0.04675, 0.0),
}
ABDUCTION_OFFSET = 0.08  # lateral distance from the abduction axis to the leg's plane
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
FOOT_RADIUS = 0.023
# Standing pose per leg (abduction, hip, knee), Go1's home pose; torso height above
# flat ground when standing in it.
STAND_JOINTS = (0.0, 0.9, -1.8)
STAND_HEIGHT = 0.288
BODY_LENGTH = 0.645  # nose to tail tip, Go1 datasheet; tasks size holes by it.

# Sensors whose touch means the walker has fallen (a non-foot body on the ground).
FALL_TOUCH_SENSORS = ("torso_touch", "head_touch") + tuple(
  f"{leg}_{part}_touch" for leg in LEGS for part in ("thigh", "calf")
)
FOOT_TOUCH_SENSORS = tuple(f"{leg}_foot_touch" for leg in LEGS)
ACTUATOR_FORCE_SENSORS = tuple(f"{name}_force" for name in JOINT_NAMES)


class Quadruped(walker_base.MJCFWalker):
  """A 12-actuator dog-like quadruped with position (PD) actuators (`marker_rgba` colours
  the front thighs, as dm_control's Ant does)."""

  XML_PATH = _XML_PATH
  FOOT_NAMES = tuple(f"{leg}_foot" for leg in LEGS)
  FOOT_TOUCH_SENSORS = FOOT_TOUCH_SENSORS
  FALL_TOUCH_SENSORS = FALL_TOUCH_SENSORS
  ACTUATOR_FORCE_SENSORS = ACTUATOR_FORCE_SENSORS
  MARKER_GEOMS = ("front_left_thigh", "front_right_thigh")

  def _build_observables(self):
    return QuadrupedObservables(self)

  @property
  def upright_pose(self):
    qpos = np.tile(STAND_JOINTS, len(LEGS))
    return base.WalkerPose(qpos=qpos, xpos=(0, 0, STAND_HEIGHT))

  @composer.cached_property
  def end_effectors(self):
    # The calves carry the feet; legacy_base collects their geoms as end effectors, so
    # the foot sphere and the lower leg count as allowed ground contact.
    return tuple(self._mjcf_root.find("body", f"{leg}_calf") for leg in LEGS)


class QuadrupedObservables(walker_base.MJCFWalkerObservables):
  """Observables of the quadruped: the shared set (foot contacts in `LEGS` order)."""
