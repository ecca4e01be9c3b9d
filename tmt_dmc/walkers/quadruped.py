"""A dog-like quadruped walker with Unitree Go1 proportions, for dm_control Composer.

The MJCF lives in `assets/quadruped.xml` (sources of every figure are cited there). The
walker follows `dm_control.locomotion.walkers.ant.Ant`: it subclasses
`legacy_base.Walker`, so it drops unchanged into dm_control's own arenas and tasks
(`corridors.GapsCorridor` with `RunThroughCorridor`, `floors.Floor` with `GoToTarget`).
"""

import os

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_control.locomotion.walkers import base, legacy_base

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


class Quadruped(legacy_base.Walker):
  """A 12-actuator dog-like quadruped with position (PD) actuators."""

  def _build(self, name="walker", marker_rgba=None, initializer=None):
    """Build a quadruped walker.

    Args:
      name: name of the walker (the MJCF model's namespace).
      marker_rgba: optional colour for the front legs, as dm_control's Ant does.
      initializer: optional `WalkerInitializer`, or a sequence of them.
    """
    super()._build(initializer=initializer)
    self._mjcf_root = mjcf.from_path(_XML_PATH)
    if name:
      self._mjcf_root.model = name
    if marker_rgba is not None:
      for geom in self.marker_geoms:
        geom.set_attributes(rgba=marker_rgba)
    self._prev_action = np.zeros(self.action_spec.shape, self.action_spec.dtype)

  def initialize_episode(self, physics, random_state):
    self._prev_action = np.zeros_like(self._prev_action)

  def apply_action(self, physics, action, random_state):
    super().apply_action(physics, action, random_state)
    self._prev_action[:] = action

  def _build_observables(self):
    return QuadrupedObservables(self)

  @property
  def mjcf_model(self):
    return self._mjcf_root

  @property
  def upright_pose(self):
    qpos = np.tile(STAND_JOINTS, len(LEGS))
    return base.WalkerPose(qpos=qpos, xpos=(0, 0, STAND_HEIGHT))

  @property
  def marker_geoms(self):
    return [
      self._mjcf_root.find("geom", "front_left_thigh"),
      self._mjcf_root.find("geom", "front_right_thigh"),
    ]

  @composer.cached_property
  def actuators(self):
    return tuple(self._mjcf_root.find_all("actuator"))

  @composer.cached_property
  def root_body(self):
    return self._mjcf_root.find("body", "torso")

  @composer.cached_property
  def bodies(self):
    return tuple(self._mjcf_root.find_all("body"))

  @composer.cached_property
  def mocap_tracking_bodies(self):
    return self.bodies

  @composer.cached_property
  def observable_joints(self):
    return tuple(actuator.joint for actuator in self.actuators)

  @composer.cached_property
  def end_effectors(self):
    # The calves carry the feet; legacy_base collects their geoms as end effectors, so
    # the foot sphere and the lower leg count as allowed ground contact.
    return tuple(self._mjcf_root.find("body", f"{leg}_calf") for leg in LEGS)

  @composer.cached_property
  def foot_geoms(self):
    return tuple(self._mjcf_root.find("geom", f"{leg}_foot") for leg in LEGS)

  @composer.cached_property
  def foot_sites(self):
    return tuple(self._mjcf_root.find("site", f"{leg}_foot") for leg in LEGS)

  @composer.cached_property
  def ground_contact_geoms(self):
    return self.foot_geoms

  @composer.cached_property
  def egocentric_camera(self):
    return self._mjcf_root.find("camera", "egocentric")

  @composer.cached_property
  def side_camera(self):
    return self._mjcf_root.find("camera", "side")

  @composer.cached_property
  def foot_touch_sensors(self):
    return tuple(self._mjcf_root.find("sensor", n) for n in FOOT_TOUCH_SENSORS)

  @composer.cached_property
  def fall_touch_sensors(self):
    return tuple(self._mjcf_root.find("sensor", n) for n in FALL_TOUCH_SENSORS)

  @composer.cached_property
  def actuator_force_sensors(self):
    return tuple(self._mjcf_root.find("sensor", n) for n in ACTUATOR_FORCE_SENSORS)

  def aliveness(self, physics):
    """In [-1, 0]: 0 upright, -1 upside down (the torso's z axis against gravity)."""
    return (physics.bind(self.root_body).xmat[-1] - 1.0) / 2.0

  def has_fallen(self, physics):
    """True when a non-foot body (torso, head, thigh or knee) touches anything."""
    return bool(np.any(physics.bind(self.fall_touch_sensors).sensordata > 0.0))

  @property
  def prev_action(self):
    return self._prev_action


class QuadrupedObservables(legacy_base.WalkerObservables):
  """Observables of the quadruped, beyond the legacy walker's standard set."""

  @composer.observable
  def sensors_touch(self):
    return observable.MJCFFeature("sensordata", self._entity.foot_touch_sensors)

  @composer.observable
  def foot_contacts(self):
    """1 where a foot touches the ground, per leg in `LEGS` order."""
    sensors = self._entity.foot_touch_sensors

    def contacts(physics):
      return (physics.bind(sensors).sensordata > 0.0).astype(np.float64)

    return observable.Generic(contacts)

  @composer.observable
  def sensors_velocimeter(self):
    return observable.MJCFFeature("sensordata", self._entity.mjcf_model.sensor.velocimeter)

  @composer.observable
  def prev_action(self):
    return observable.Generic(lambda physics: self._entity.prev_action)

  @property
  def proprioception(self):
    return [
      self.joints_pos,
      self.joints_vel,
      self.body_height,
      self.end_effectors_pos,
      self.world_zaxis,
      self.foot_contacts,
    ] + self._collect_from_attachments("proprioception")

  @property
  def kinematic_sensors(self):
    return [
      self.sensors_gyro,
      self.sensors_accelerometer,
      self.sensors_velocimeter,
      self.sensors_framequat,
    ] + self._collect_from_attachments("kinematic_sensors")
