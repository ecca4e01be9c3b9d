"""Goal reach: walk to a target on a floor and come to rest there, standing or sitting.

The target is placed at a random distance (`distance_min`..`distance_max`, m) and
bearing from the start. The task succeeds when the torso is within `radius` of the
target, the walker is in a resting motion (one of nominal speed 0: the dog's stand or sit,
the biped's stand), and it has stayed slower than 0.2 m/s for `rest_s` seconds. Falling
ends the episode. The walker is the vocabulary's character.
"""

import numpy as np
from dm_control import composer
from dm_control.locomotion.arenas import floors

from tmt_dmc import motions, utils
from tmt_dmc.tasks import imitation, planners
from tmt_dmc.tasks.imitation import Imitation
from tmt_dmc.tasks.registry import register

# The dog's motions the planner drives: canter when far, trot when near, then stand (or sit).
VOCABULARY = ("trot", "canter", "stand", "sit")


def resting_motions(vocabulary):
  """The motions of `vocabulary` that stay in place (nominal speed 0): where the task may
  end. A vocabulary without one is a ValueError naming its motions' speeds."""
  speeds = {name: motions.get(name).speed for name in vocabulary}
  resting = tuple(name for name, speed in speeds.items() if speed <= 0.0)
  if not resting:
    raise ValueError(
      f"goal_reach needs a motion that stays in place (speed 0) to rest on the target; "
      f"the vocabulary's speeds are {speeds}"
    )
  return resting


def motion_roles(vocabulary):
  """(far, near, rest): the fastest and the slowest moving motion of `vocabulary` (the
  near one turns the tightest) and its first resting one, by their nominal speeds: the
  dog's canter, trot and stand, the biped's jog (or run), walk and stand."""
  rest = resting_motions(vocabulary)[0]
  moving = sorted((motions.get(n).speed, n) for n in vocabulary if motions.get(n).speed > 0.0)
  if not moving:
    raise ValueError(f"goal_reach needs a moving motion to reach the target; got {vocabulary}")
  return moving[-1][1], moving[0][1], rest


class GoalReach(Imitation):
  """Reach a random target and rest on it."""

  def __init__(
    self,
    walker,
    vocabulary=VOCABULARY,
    distance_min=3.0,
    distance_max=10.0,
    radius=0.5,
    rest_s=1.0,
    obstacles=(),
    **kwargs,
  ):
    if not 0.0 < distance_min <= distance_max < np.inf:
      raise ValueError(
        f"need 0 < distance_min <= distance_max, finite metres; got {distance_min}, {distance_max}"
      )
    utils.check_finite("radius", radius, 0.0, low_open=True)
    utils.check_finite("rest_s", rest_s, 0.0, low_open=True)
    arena = floors.Floor(size=(distance_max + 4.0, distance_max + 4.0))
    kwargs.setdefault("directive", (0.0, 0.0))
    super().__init__(
      walker, arena, list(vocabulary), start_position=(0.0, 0.0), start_yaw=0.0, **kwargs
    )
    self.resting = resting_motions(vocabulary)
    self._distance = (float(distance_min), float(distance_max))
    self.radius = float(radius)
    self._rest_steps = max(1, round(rest_s / self.control_timestep))
    # Obstacles: (x, y, half size) boxes; a target inside one is refused.
    self.obstacles = [tuple(map(float, box)) for box in obstacles]
    for k, (x, y, half) in enumerate(self.obstacles):
      arena.mjcf_model.worldbody.add(
        "geom",
        name=f"obstacle_{k}",
        type="box",
        pos=(x, y, half),
        size=(half, half, half),
        rgba=(0.6, 0.3, 0.3, 1),
      )
    self._marker = arena.mjcf_model.worldbody.add(
      "site", name="target", type="cylinder", size=(self.radius, 0.005), rgba=(0.9, 0.2, 0.2, 0.5)
    )
    self.target = np.zeros(2)
    self._resting_steps = 0

  @property
  def arena(self):
    return self._arena

  def set_target(self, target):
    target = np.asarray(target, dtype=np.float64)
    for x, y, half in self.obstacles:
      if abs(target[0] - x) <= half + self.radius and abs(target[1] - y) <= half + self.radius:
        raise ValueError(
          f"target {tuple(target.round(2))} lies inside the obstacle at ({x}, {y}) of half "
          f"size {half} (with the {self.radius} m radius)"
        )
    self.target = target

  def initialize_episode_mjcf(self, random_state):
    distance = random_state.uniform(*self._distance)
    bearing = random_state.uniform(-np.pi, np.pi)
    for _ in range(100):
      try:
        self.set_target(distance * np.array([np.cos(bearing), np.sin(bearing)]))
        break
      except ValueError:
        bearing = random_state.uniform(-np.pi, np.pi)
    self._marker.pos = (self.target[0], self.target[1], 0.005)

  def initialize_episode(self, physics, random_state):
    super().initialize_episode(physics, random_state)
    self._resting_steps = 0

  def distance(self, physics):
    return float(np.linalg.norm(self.target - self.torso_xy(physics)))

  def after_step(self, physics, random_state):
    super().after_step(physics, random_state)
    speed = float(np.linalg.norm(physics.data.qvel[self._index.root_qvel][:2]))
    resting = (
      self.motion.name in self.resting and speed < 0.2 and self.distance(physics) < self.radius
    )
    self._resting_steps = self._resting_steps + 1 if resting else 0
    if not self.fallen and self._resting_steps >= self._rest_steps:
      self.success = True

  def get_reward(self, physics):
    return 0.0 if self.fallen else float(np.exp(-self.distance(physics)))

  def metrics(self, physics):
    return {
      **super().metrics(physics),
      "distance": self.distance(physics),
      "target": self.target.tolist(),
    }

  def describe(self):
    return "target"


def goal_reach_planner(controller, runner):
  """The task's planner, on the controller's motions (`motion_roles`): the dog canters
  when far if it has a canter, and trots near."""
  far, near, rest = motion_roles(tuple(controller.templates))
  return planners.GoalReachPlanner(
    controller, runner, far_motion=far, near_motion=near, rest_motion=rest
  )


@register(
  "goal_reach",
  vocabulary=VOCABULARY,
  planner=goal_reach_planner,
  options=("distance_min", "distance_max"),
)
def goal_reach(
  random_state=None,
  environment_kwargs=None,
  *,
  distance_min=3.0,
  distance_max=10.0,
  radius=0.5,
  rest_s=1.0,
  obstacles=(),
  vocabulary=VOCABULARY,
  **imitation_kwargs,
):
  """A `composer.Environment` of the goal-reach task.

  Args:
    random_state: seed or `np.random.RandomState` of the episodes (the target's place).
    environment_kwargs: `composer.Environment` settings (default: a 40 s time limit).
    distance_min: nearest target from the start, m.
    distance_max: farthest target from the start, m.
    radius: how near the target the torso must come to rest, m.
    rest_s: how long it must rest there, slower than 0.2 m/s, s.
    obstacles: (x, y, half size) boxes on the floor, m; targets are placed outside them.
    vocabulary: the motions the walker can be switched between (the controller's).
    **imitation_kwargs: further `Imitation` settings (`action_scale`, `push_dv`, ...).
  """
  task = GoalReach(
    imitation.walker_for(vocabulary),
    vocabulary=vocabulary,
    distance_min=distance_min,
    distance_max=distance_max,
    radius=radius,
    rest_s=rest_s,
    obstacles=obstacles,
    **imitation_kwargs,
  )
  kwargs = {"time_limit": 40.0, "strip_singleton_obs_buffer_dim": True}
  kwargs.update(environment_kwargs or {})
  return composer.Environment(task, random_state=random_state, **kwargs)
