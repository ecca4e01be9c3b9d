"""What every walker of this package shares: an MJCF file, named feet and sensors, the
fall test and the observables the batched engine and the tasks read.

A walker subclasses `MJCFWalker` (itself a dm_control `legacy_base.Walker`, so it drops
into dm_control's arenas and tasks) and names its file and parts as class attributes;
`tmt_dmc/walkers/quadruped.py` and `biped.py` are the two.
"""

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_control.locomotion.walkers import legacy_base


class MJCFWalker(legacy_base.Walker):
  """A position-actuated walker read from an MJCF file, its parts named by the subclass.

  Class attributes: `XML_PATH`; `FOOT_NAMES` (each foot's geom and site); the sensors
  `FOOT_TOUCH_SENSORS`, `FALL_TOUCH_SENSORS` and `ACTUATOR_FORCE_SENSORS`; `MARKER_GEOMS`
  (geoms `marker_rgba` colours).
  """

  XML_PATH = None
  FOOT_NAMES = ()
  FOOT_TOUCH_SENSORS = ()
  FALL_TOUCH_SENSORS = ()
  ACTUATOR_FORCE_SENSORS = ()
  MARKER_GEOMS = ()

  def _build(self, name="walker", marker_rgba=None, initializer=None):
    """Build the walker.

    Args:
      name: name of the walker (the MJCF model's namespace).
      marker_rgba: optional colour for the marker geoms, as dm_control's Ant does.
      initializer: optional `WalkerInitializer`, or a sequence of them.
    """
    super()._build(initializer=initializer)
    self._mjcf_root = mjcf.from_path(self.XML_PATH)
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

  @property
  def mjcf_model(self):
    return self._mjcf_root

  @property
  def marker_geoms(self):
    return [self._mjcf_root.find("geom", name) for name in self.MARKER_GEOMS]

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
  def foot_geoms(self):
    return tuple(self._mjcf_root.find("geom", foot) for foot in self.FOOT_NAMES)

  @composer.cached_property
  def foot_sites(self):
    return tuple(self._mjcf_root.find("site", foot) for foot in self.FOOT_NAMES)

  @composer.cached_property
  def ground_contact_geoms(self):
    return self.foot_geoms

  @composer.cached_property
  def egocentric_camera(self):
    return self._mjcf_root.find("camera", "egocentric")

  @composer.cached_property
  def side_camera(self):
    return self._mjcf_root.find("camera", "side")

  def _sensors(self, names):
    return tuple(self._mjcf_root.find("sensor", n) for n in names)

  @composer.cached_property
  def foot_touch_sensors(self):
    return self._sensors(self.FOOT_TOUCH_SENSORS)

  @composer.cached_property
  def fall_touch_sensors(self):
    return self._sensors(self.FALL_TOUCH_SENSORS)

  @composer.cached_property
  def actuator_force_sensors(self):
    return self._sensors(self.ACTUATOR_FORCE_SENSORS)

  def aliveness(self, physics):
    """In [-1, 0]: 0 upright, -1 upside down (the torso's z axis against gravity)."""
    return (physics.bind(self.root_body).xmat[-1] - 1.0) / 2.0

  def has_fallen(self, physics):
    """True when a body of `FALL_TOUCH_SENSORS` (not a foot) touches anything."""
    return bool(np.any(physics.bind(self.fall_touch_sensors).sensordata > 0.0))

  @property
  def prev_action(self):
    return self._prev_action


class MJCFWalkerObservables(legacy_base.WalkerObservables):
  """Observables beyond the legacy walker's standard set: touch, contacts, velocimeter."""

  @composer.observable
  def sensors_touch(self):
    return observable.MJCFFeature("sensordata", self._entity.foot_touch_sensors)

  @composer.observable
  def foot_contacts(self):
    """1 where a foot touches the ground, per foot in `FOOT_NAMES` order."""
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
