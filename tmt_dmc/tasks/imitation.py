"""The imitation task in Composer form: the walker tracks one motion cycle on a floor.

The same task as the batched training environment (`tmt_dmc.sim.BatchedQuadrupedEnv`):
the same reference state initialization, residual action mapping, observation vector,
reward and fall test, so a template can be watched and evaluated in Composer.
"""

import functools

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_control.locomotion.arenas import floors
from dm_env import specs

from tmt_dmc import characters, motions
from tmt_dmc.sim import env as batched_env
from tmt_dmc.sim import observations, rewards
from tmt_dmc.sim.physics import ModelIndex
from tmt_dmc.tasks.registry import register


class Imitation(composer.Task):
  """Track `motion` from a random phase; the episode ends when the walker falls."""

  def __init__(
    self,
    walker,
    arena,
    motion,
    action_scale=0.4,
    physics_timestep=batched_env.PHYSICS_TIMESTEP,
    control_timestep=batched_env.CONTROL_TIMESTEP,
    start_phase=None,
    directive=None,
    push_dv=0.0,
    push_interval=2.0,
    push_duration=0.1,
    start_position=(0.0, 0.0),
    start_yaw=None,
  ):
    """Builds the task.

    Args:
      walker: a walker of the motions' character (`walker_for(motion)` builds one).
      arena: the arena to walk on (a `floors.Floor` in `imitation(...)`).
      motion: a registered motion name, a clip path or a `Motion`, or a sequence of them
        (a vocabulary, all of one character).
      action_scale: radians of residual joint target at full action.
      physics_timestep, control_timestep: seconds.
      start_phase: the phase to start at (random by default).
      directive: fixed (forward speed m/s, turning rate rad/s); random in the
        motion's range by default.
      push_dv, push_interval, push_duration: every `push_interval` s a horizontal push
        in a random direction changes the torso's velocity by `push_dv` m/s over
        `push_duration` s (the batched env's protocol); 0 disables pushes.
      start_position: (x, y) of the torso at the start.
      start_yaw: heading at the start, radians (random by default).
    """
    self._walker = walker
    self._arena = arena
    # `motion` may be one motion or a vocabulary (a sequence): the task then tracks the
    # active one, and `switch` hands the walker to another mid-motion (TMT's switch).
    self.motions = _as_motions(motion)
    self.character = character_of(self.motions)
    self.active = 0
    self._action_scale = float(action_scale)
    self._start_phase = start_phase
    self._start_position = np.asarray(start_position, dtype=np.float64)
    self._start_yaw = start_yaw
    self._fixed_directive = None if directive is None else np.asarray(directive, float)
    self._push_dv, self._push_interval, self._push_duration = push_dv, push_interval, push_duration
    self._steps = 0
    self._push_steps_left = 0
    self._push_force = np.zeros(3)
    self.transitions = []
    self._arena.add_free_entity(self._walker)
    self.set_timesteps(physics_timestep=physics_timestep, control_timestep=control_timestep)
    self.phase = 0.0
    self.directive = np.zeros(2)
    self.fallen = False
    self.success = False  # goal tasks set it; imitation never ends in success
    self._index = None

    # Cameras need OpenGL; keep them off unless a user enables them.
    self._walker.observables.egocentric_camera.enabled = False
    for obs in self._walker.observables.proprioception + self._walker.observables.kinematic_sensors:
      obs.enabled = True
    self._task_observables = {
      "observation": observable.Generic(self._observation),
      "phase": observable.Generic(lambda physics: np.array([self.phase])),
      "directive": observable.Generic(lambda physics: self.directive.copy()),
    }
    for obs in self._task_observables.values():
      obs.enabled = True

  @property
  def root_entity(self):
    return self._arena

  @property
  def walker(self):
    return self._walker

  @property
  def motion(self):
    """The motion being tracked now."""
    return self.motions[self.active]

  def switch(self, motion, phase, directive=None):
    """Tracks `motion` (a name or an index of `motions`) from `phase` on."""
    names = [m.name for m in self.motions]
    if isinstance(motion, str):
      if motion not in names:
        raise ValueError(f"unknown motion {motion!r}; this task has {', '.join(names)}")
      motion = names.index(motion)
    previous = self.motion.name
    self.active = int(motion)
    self.phase = float(motions.check_phase(phase))
    if directive is not None:
      self.directive = np.asarray(directive, dtype=np.float64).copy()
    # (time s, from, to, destination phase): what the task's metrics report.
    self.transitions.append(
      (round(self._steps * self.control_timestep, 3), previous, self.motion.name, self.phase)
    )

  @property
  def task_observables(self):
    return self._task_observables

  def action_spec(self, physics):
    joints = self.character.num_joints
    return specs.BoundedArray(
      (joints,), np.float64, -np.ones(joints), np.ones(joints), name="residual"
    )

  def after_compile(self, physics, random_state):
    self._index = ModelIndex.from_physics(physics, self._walker, self.character)

  def _split_state(self, physics):
    index, qpos, qvel = self._index, physics.data.qpos, physics.data.qvel
    return (
      qpos[index.root_qpos][None],
      qvel[index.root_qvel][None],
      qpos[index.joint_qpos][None],
      qvel[index.joint_qvel][None],
    )

  def _observation(self, physics):
    root_qpos, root_qvel, joint_qpos, joint_qvel = self._split_state(physics)
    foot_touch = physics.data.sensordata[self._index.foot_touch][None]
    return observations.observe(
      root_qpos,
      root_qvel,
      joint_qpos,
      joint_qvel,
      foot_touch,
      self._walker.prev_action[None],
      np.array([self.phase]),
      self.directive[None],
    )[0]

  def initialize_episode(self, physics, random_state):
    self._walker.initialize_episode(physics, random_state)
    self.active = 0  # every episode starts in the first motion of the vocabulary
    self.transitions = []
    if self._start_phase is None:
      self.phase = float(random_state.uniform())
    else:
      self.phase = float(motions.check_phase(self._start_phase))
    low, high = batched_env.directive_range(self.motion)
    self.directive = random_state.uniform(low, high)
    if self._fixed_directive is not None:
      self.directive = self._fixed_directive.copy()
    self._steps = 0
    self._push_steps_left = 0
    yaw = random_state.uniform(-np.pi, np.pi) if self._start_yaw is None else self._start_yaw
    qpos, qvel = batched_env.reference_qpos_qvel(
      self.motion,
      self.phase,
      yaw,
      self._index,
      physics.model.qpos0,
      physics.model.nv,
      self.directive[0],
    )
    qpos[0, self._index.root_qpos.start : self._index.root_qpos.start + 2] = self._start_position
    physics.data.qpos[:] = qpos[0]
    physics.data.qvel[:] = qvel[0]
    physics.forward()
    self.fallen = False
    self.success = False

  def before_step(self, physics, action, random_state):
    action = np.clip(action, -1.0, 1.0)
    target = self.motion.joint_angles(self.phase, self.directive[0]) + self._action_scale * action
    ctrl = np.clip(target, self._index.ctrl_low, self._index.ctrl_high)
    # The walker's prev_action is what the policy sent, as in the batched env.
    physics.bind(self._walker.actuators).ctrl = ctrl
    self._walker.prev_action[:] = action
    self._apply_pushes(physics, random_state)

  def torso_xy(self, physics):
    return physics.data.qpos[self._index.root_qpos][:2].copy()

  def torso_x(self, physics):
    return float(physics.data.qpos[self._index.root_qpos][0])

  def heading(self, physics):
    """The torso's yaw, rad."""
    w, x, y, z = physics.data.qpos[self._index.root_qpos][3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

  @property
  def time_s(self):
    return round(self._steps * self.control_timestep, 3)

  def _apply_pushes(self, physics, random_state):
    """The batched env's push protocol (`BatchedQuadrupedEnv._pushes`), for one world."""
    if self._push_dv <= 0.0:
      return
    interval = max(1, round(self._push_interval / self.control_timestep))
    if self._steps % interval == interval - 1 and self._push_steps_left == 0:
      angle = random_state.uniform(-np.pi, np.pi)
      mass = physics.bind(self._walker.root_body).subtreemass
      force = mass * self._push_dv / self._push_duration
      self._push_force = force * np.array([np.cos(angle), np.sin(angle), 0.0])
      self._push_steps_left = max(1, round(self._push_duration / self.control_timestep))
    torso = physics.bind(self._walker.root_body)
    if self._push_steps_left > 0:
      torso.xfrc_applied[:3] = self._push_force
      self._push_steps_left -= 1
    else:
      torso.xfrc_applied[:3] = 0.0

  @property
  def pushing(self):
    """True while a push is being applied."""
    return self._push_steps_left > 0

  def after_substep(self, physics, random_state):
    self._walker.after_substep(physics, random_state)
    if self._walker.has_fallen(physics):
      self.fallen = True

  def after_step(self, physics, random_state):
    self._steps += 1
    control_period = self.control_timestep / self.motion.period
    self.phase = (self.phase + control_period) % 1.0
    torso_height = physics.data.qpos[self._index.root_qpos][2]
    if torso_height < self.character.min_torso_height:
      self.fallen = True

  def get_reward(self, physics):
    if self.fallen:
      return 0.0
    terms = rewards.imitation_terms(
      self.motion, np.array([self.phase]), self.directive[None], *self._split_state(physics)
    )
    return float(sum(rewards.WEIGHTS[name] * value[0] for name, value in terms.items()))

  def should_terminate_episode(self, physics):
    return self.fallen or self.success

  def metrics(self, physics):
    """What a user reads after an episode; goal tasks add their own entries."""
    return {
      "success": self.success,
      "fallen": self.fallen,
      "time_s": self.time_s,
      "transitions": list(self.transitions),
    }

  def describe(self):
    """A few words on the task's setting, for a figure's title."""
    return "/".join(m.name for m in self.motions)

  def landmarks(self):
    """(x start, x end, label) stretches of the arena a timeline marks (the holes)."""
    return []

  def get_discount(self, physics):
    return 0.0 if self.fallen else 1.0


def imitation(
  motion, random_state=None, environment_kwargs=None, floor_half_size=None, **task_kwargs
):
  """A `composer.Environment` of the imitation task for `motion` on a flat floor.

  floor_half_size: metres from the start to the floor's edge (the rendered floor; the
  collision plane is infinite). By default far enough for the motion's top speed over the
  whole time limit in any heading: dm_control's default floor is 16 m across, and a jump
  leaves it in about 3 s, after which a video shows the dog over black.
  """
  kwargs = {"time_limit": 20.0, "strip_singleton_obs_buffer_dim": True}
  kwargs.update(environment_kwargs or {})
  if floor_half_size is None:
    top_speed = max(float(batched_env.directive_range(m)[1][0]) for m in _as_motions(motion))
    seconds = float(kwargs["time_limit"]) if np.isfinite(kwargs["time_limit"]) else 20.0
    # 10 m past the farthest point: the side camera looks some way ahead along the floor.
    floor_half_size = max(8.0, top_speed * seconds + 10.0)
  if floor_half_size <= 0.0:
    raise ValueError(f"floor_half_size is a positive distance in metres, got {floor_half_size}")
  arena = floors.Floor(size=(floor_half_size, floor_half_size))
  task = Imitation(walker=walker_for(motion), arena=arena, motion=motion, **task_kwargs)
  return composer.Environment(task, random_state=random_state, **kwargs)


def _as_motions(motion):
  if isinstance(motion, str) or not isinstance(motion, (list, tuple)):
    motion = (motion,)
  return tuple(motions.get(m) if isinstance(m, str) else m for m in motion)


def character_of(vocabulary):
  """The one `Character` of a vocabulary's motions (names, clip paths or `Motion`s)."""
  found = sorted({m.character for m in _as_motions(vocabulary)})
  if len(found) != 1:
    raise ValueError(f"a task's motions need one character; these have {found}")
  return characters.get(found[0])


def walker_for(vocabulary):
  """A new walker of the character of `vocabulary` (a motion or a sequence of them)."""
  return character_of(vocabulary).walker()


# One imitation task per built-in motion: `tasks.load("imitation_trot")`; motions
# registered later get theirs from `imitation_task_for`.
for _name in motions.MOTIONS:
  register(f"imitation_{_name}", functools.partial(imitation, _name), vocabulary=(_name,))


def imitation_task_for(name):
  """Registers `imitation_<name>` for a registered motion (or clip path); returns the name."""
  motion = motions.resolve(name)
  task = f"imitation_{motion}"
  register(task, functools.partial(imitation, motion), vocabulary=(motion,))
  return task
