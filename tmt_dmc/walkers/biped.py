"""A humanoid biped walker of human proportions (1.70 m, 65 kg), for dm_control Composer.

The MJCF lives in `assets/biped.xml` (sources of every figure are cited there). Like the
quadruped and `dm_control.locomotion.walkers.ant.Ant`, the walker subclasses
`legacy_base.Walker`, so it drops unchanged into dm_control's own arenas and tasks
(`floors.Floor`, `corridors.EmptyCorridor` with `RunThroughCorridor`).

21 position-controlled joints, in the order of actions and observations: per leg (left,
then right) hip yaw, roll and pitch, knee, ankle pitch and roll; the waist's pitch, roll
and yaw; per arm (left, then right) shoulder pitch and roll, and elbow.
"""

import os

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_control.locomotion.walkers import base

from tmt_dmc.walkers import base as walker_base

_XML_PATH = os.path.join(os.path.dirname(__file__), "assets", "biped.xml")

SIDES = ("left", "right")
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
WAIST_JOINTS = ("waist_pitch", "waist_roll", "waist_yaw")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "elbow")
JOINT_NAMES = (
  tuple(f"{side}_{joint}" for side in SIDES for joint in LEG_JOINTS)
  + WAIST_JOINTS
  + tuple(f"{side}_{joint}" for side in SIDES for joint in ARM_JOINTS)
)
FEET = tuple(f"{side}_foot" for side in SIDES)

# Leg geometry, in metres, read by the inverse kinematics. These must equal the MJCF;
# tests/test_biped.py checks them against the compiled model.
HIP_OFFSETS = {"left": (0.0, 0.09, 0.0), "right": (0.0, -0.09, 0.0)}
THIGH_LENGTH = 0.42  # hip joint centre to knee
SHIN_LENGTH = 0.42  # knee to ankle
# The sole box: its centre (the foot's reference point) from the ankle, in the foot
# frame, and its half sizes. The ankle stands ANKLE_HEIGHT above a flat sole.
FOOT_CENTRE = (0.08, 0.0, -0.036)
FOOT_HALF_SIZE = (0.13, 0.0475, 0.03)
ANKLE_HEIGHT = 0.066
HEIGHT = 1.70  # standing straight, sole to the crown
MASS = 65.0

# Standing pose: knees bent STAND_KNEE, each ankle STAND_ANKLE_BEHIND behind its hip (so
# that the body's centre of mass is over the middle of the feet), feet flat under the
# hips; arms hanging a little away from the body, elbows a little bent.
STAND_KNEE = 0.2
STAND_ANKLE_BEHIND = 0.04
_HALF_KNEE = 0.5 * STAND_KNEE
_HIP = float(np.arcsin(STAND_ANKLE_BEHIND / (2 * THIGH_LENGTH * np.cos(_HALF_KNEE))) - _HALF_KNEE)
STAND_LEG = (0.0, 0.0, _HIP, STAND_KNEE, -(_HIP + STAND_KNEE), 0.0)
STAND_WAIST = (0.0, 0.0, 0.0)
STAND_ARMS = {"left": (0.0, 0.12, -0.25), "right": (0.0, -0.12, -0.25)}
STAND_JOINTS = STAND_LEG + STAND_LEG + STAND_WAIST + STAND_ARMS["left"] + STAND_ARMS["right"]
# Torso (pelvis) height above flat ground in the standing pose.
STAND_HEIGHT = float(
  ANKLE_HEIGHT + 2 * THIGH_LENGTH * np.cos(_HIP + _HALF_KNEE) * np.cos(_HALF_KNEE)
)

# Sensors whose touch means the walker has fallen: anything but a foot on the ground.
FALL_BODIES = ("torso", "chest", "head") + tuple(
  f"{side}_{part}" for part in ("thigh", "shin", "upper_arm", "forearm", "hand") for side in SIDES
)
FALL_TOUCH_SENSORS = tuple(f"{body}_touch" for body in FALL_BODIES)
FOOT_TOUCH_SENSORS = tuple(f"{foot}_touch" for foot in FEET)
ACTUATOR_FORCE_SENSORS = tuple(f"{name}_force" for name in JOINT_NAMES)


class Biped(walker_base.MJCFWalker):
  """A 21-actuator humanoid biped with position (PD) actuators (`marker_rgba` colours the
  chest)."""

  XML_PATH = _XML_PATH
  FOOT_NAMES = FEET
  FOOT_TOUCH_SENSORS = FOOT_TOUCH_SENSORS
  FALL_TOUCH_SENSORS = FALL_TOUCH_SENSORS
  ACTUATOR_FORCE_SENSORS = ACTUATOR_FORCE_SENSORS
  MARKER_GEOMS = ("chest",)

  def _build_observables(self):
    return BipedObservables(self)

  @property
  def upright_pose(self):
    return base.WalkerPose(qpos=np.array(STAND_JOINTS), xpos=(0, 0, STAND_HEIGHT))

  @composer.cached_property
  def head(self):
    return self._mjcf_root.find("body", "head")

  @composer.cached_property
  def end_effectors(self):
    # Feet and hands, as dm_control's humanoids list them; the feet come first.
    return tuple(self._mjcf_root.find("body", body) for body in FEET + ("left_hand", "right_hand"))


class BipedObservables(walker_base.MJCFWalkerObservables):
  """Observables of the biped, beyond the shared set: the head's height."""

  @composer.observable
  def head_height(self):
    return observable.MJCFFeature("xpos", self._entity.head)[2]
