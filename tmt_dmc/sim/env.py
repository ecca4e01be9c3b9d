"""A TorchRL environment of N quadrupeds imitating one motion, on the batched engine.

`BatchedQuadrupedEnv` has `batch_size=[num_worlds]`. Every `step` advances all worlds
by one control period in one threaded `mujoco.rollout` call; observations, rewards and
terminations are computed with numpy over the whole batch. It supports TorchRL's
partial resets (the `_reset` mask), exact state capture and restore (`get_state`,
`set_state`, act included), external pushes, and per-world divergence detection: a
world whose physics blows up is reset on its own and counted, never crashing a run.
"""

import dataclasses

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from tmt_dmc import characters, motions, utils
from tmt_dmc.sim import observations, rewards
from tmt_dmc.sim.physics import BatchedPhysics, ModelIndex, build_model

PHYSICS_TIMESTEP = 0.005
CONTROL_TIMESTEP = 0.025
# The torso below the character's `min_torso_height` counts as a fall even without a
# touching body part (the quadruped's, kept here for code that reads it).
MIN_TORSO_HEIGHT = characters.get(characters.DEFAULT).min_torso_height


def batched_specs(num_worlds, observation_shapes, num_actions):
  """(observation, action, reward, done) specs of a batched env of `num_worlds` worlds:
  float observations of the given shapes, actions in [-1, 1]^num_actions, one reward and
  done, terminated and truncated flags per world."""
  observation = Composite(
    **{
      key: Unbounded(shape=(num_worlds, *shape), dtype=torch.float32)
      for key, shape in observation_shapes.items()
    },
    shape=(num_worlds,),
  )
  action = Bounded(low=-1.0, high=1.0, shape=(num_worlds, num_actions), dtype=torch.float32)
  reward = Unbounded(shape=(num_worlds, 1), dtype=torch.float32)
  flag = Categorical(2, shape=(num_worlds, 1), dtype=torch.bool)
  done = Composite(
    done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(num_worlds,)
  )
  return observation, action, reward, done


# Turning rates a moving motion's templates follow, rad/s.
TURN_RATE_RANGE = (-0.5, 0.5)


def directive_range(motion):
  """(low, high) of (forward speed m/s, turning rate rad/s) for a motion: its own speed
  range (`Motion.speed_range`) and `TURN_RATE_RANGE`; zeros for a motion in place."""
  if motion.speed <= 0.0:
    return np.zeros(2), np.zeros(2)
  low, high = motion.speed_range
  return np.array([low, TURN_RATE_RANGE[0]]), np.array([high, TURN_RATE_RANGE[1]])


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  """The task a `BatchedQuadrupedEnv` sets its worlds: episodes, pushes, starts, reward.

  The defaults are the plain imitation task (no pushes, every episode started on the
  motion's own reference); `templates.config.PPOConfig` holds the ones templates train with.
  """

  max_episode_steps: int = 400
  """Episode length in control steps (400: 10 s)."""
  action_scale: float = 0.4
  """Radians of residual joint target at full action (DeepMimic-style PD targets)."""
  push_dv: float = 0.0
  """Training pushes: torso speed change in m/s (0: no pushes)."""
  push_interval: float = 2.0
  """Seconds between pushes."""
  push_duration: float = 0.1
  """Seconds a push lasts."""
  init_other_motions: float = 0.0
  """Fraction of episodes started in other motions, in [0, 1]."""
  init_noise: float = 0.0
  """Initial joint angle noise (rad); velocities scale with it."""
  contact_weight: float = 0.0
  """Share of the reward for feet down when the reference's are, in [0, 1]."""
  cycle_speed_weight: float = 0.0
  """Share of the reward for the forward speed averaged over the last cycle, in [0, 1]."""
  cycle_turn_weight: float = 0.0
  """Share of the reward for the turning rate averaged over the last cycle, in [0, 1]."""
  slip_weight: float = 0.0
  """Share of the reward for stance feet that stay put, in [0, 1]: feet touching the ground
  where the reference's are down, scored by their horizontal speed."""
  smooth_weight: float = 0.0
  """Share of the reward for actions that change little from one control step to the next,
  in [0, 1]: against chatter (a foot vibrating in place on the ground)."""
  cycle_speed_grace: float = 0.0
  """Cycles after a reset that the cycle-mean speed and turning terms leave unscored."""
  init_other_speeds: bool = False
  """Start other motions' episodes at random speeds of their range."""
  init_from_states: float = 0.0
  """Fraction of episodes started from given states, in [0, 1]: the env's `init_states` (in
  training, the --init_state_sources templates' own rollouts: what a switch hands over)."""
  directive_edges: float = 0.0
  """Fraction of episodes whose speed directive is drawn from the outer tenths of the range."""

  def check(self, has_init_states=False):
    """ValueError naming the first setting out of its range (NaN included: it passes
    every `<` test and poisons a run); `has_init_states`: the env was given start rows."""
    utils.check_count("max_episode_steps", self.max_episode_steps)
    utils.check_finite("action_scale", self.action_scale, 0.0, low_open=True)
    utils.check_finite("push_dv", self.push_dv, low=0.0)
    utils.check_finite("push_interval", self.push_interval, low=0.0, low_open=True)
    utils.check_finite("push_duration", self.push_duration, low=0.0, low_open=True)
    utils.check_finite("init_noise", self.init_noise, low=0.0)
    utils.check_finite("cycle_speed_grace", self.cycle_speed_grace, low=0.0)
    for name in (
      "init_other_motions",
      "contact_weight",
      "cycle_speed_weight",
      "cycle_turn_weight",
      "slip_weight",
      "smooth_weight",
      "init_from_states",
      "directive_edges",
    ):
      value = getattr(self, name)
      if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} is a fraction in [0, 1], got {value}")
    if self.init_from_states > 0.0 and not has_init_states:
      raise ValueError(
        "init_from_states > 0 needs init_states, the (K, nq + nv) rows to start from"
      )
    if self.init_other_motions + self.init_from_states > 1.0:
      raise ValueError(
        f"init_other_motions + init_from_states is at most 1, got "
        f"{self.init_other_motions} + {self.init_from_states}"
      )


class BatchedQuadrupedEnv(EnvBase):
  """N worlds of the quadruped imitating `motion`, as one batched TorchRL env.

  Actions are in [-1, 1]^J (J joints of the motion's character): residual joint targets over the motion's reference
  angles at the current phase, `action_scale` radians at full scale (DeepMimic-style PD
  targets), clipped to the actuators' ranges. `config` (an `EnvConfig`; default: its
  defaults) sets the task; `init_states` are the (K, nq + nv) qpos|qvel rows that
  `config.init_from_states` starts episodes from.
  """

  def __init__(
    self,
    num_worlds=64,
    motion="trot",
    config=None,
    *,
    seed=0,
    num_threads=None,
    init_states=None,
    device="cpu",
  ):
    config = EnvConfig() if config is None else config
    if not isinstance(config, EnvConfig):
      raise TypeError(f"config must be an EnvConfig; got {type(config).__name__}")
    num_worlds = int(num_worlds)
    if num_worlds < 1:
      raise ValueError(f"num_worlds must be at least 1, got {num_worlds}")
    super().__init__(device=device, batch_size=torch.Size([num_worlds]))
    config.check(has_init_states=init_states is not None)
    self.config = config
    self.motion = motions.get(motion) if isinstance(motion, str) else motion
    self.character = characters.get(self.motion.character)
    self.num_worlds = num_worlds
    self._take_task(config)
    self._other_motions = [
      motions.get(n) for n in motions.names(self.character) if n != self.motion.name
    ]
    self._init_states = None if init_states is None else np.asarray(init_states, np.float64)
    self._build_physics(num_threads)
    self._make_state(num_worlds)
    self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = batched_specs(
      num_worlds,
      {"observation": (observations.layout(self.character).size,), "phase": (1,)},
      self.character.num_joints,
    )
    self._set_seed(seed)

  def _take_task(self, config):
    """The task's settings as attributes (checked by `EnvConfig.check`)."""
    self.max_episode_steps = int(config.max_episode_steps)
    self.action_scale = float(config.action_scale)
    # Starting some episodes from other motions' cycles teaches the template to pull
    # into its own cycle from states it would meet after a switch.
    self.init_other_motions = float(config.init_other_motions)
    self.init_noise = float(config.init_noise)
    # Other motions' starts at a random speed of their directive range (their stride-scaled
    # cycles at that speed) rather than at their nominal speed: a switch hands over a
    # canter running anywhere from 1.35 to 2.25 m/s.
    self.init_other_speeds = bool(config.init_other_speeds)
    # A share of the reward for feet down exactly when the reference's are: the imitation
    # terms see a foot touching 5 cm early as almost nothing, a gait's timing as all.
    self.contact_weight = float(config.contact_weight)
    # A share for stance feet that stay where they landed: the imitation's foot-position
    # term is relative to the root, so a foot dragged along with the body costs it nothing.
    self.slip_weight = float(config.slip_weight)
    self._previous_feet = None
    # A share for actions that change little between steps: a policy that alternates its
    # targets every step vibrates the feet in place, which no imitation term sees.
    self.smooth_weight = float(config.smooth_weight)
    self._action_change = None
    # A share of the reward for the forward speed averaged over the last cycle: the
    # per-step directive term is dominated by the in-cycle swing of a bounding gait and
    # barely sees a steady 0.1 m/s shortfall, which is what a speed directive is about.
    self.cycle_speed_weight = float(config.cycle_speed_weight)
    self._cycle_steps = max(1, round(self.motion.period / CONTROL_TIMESTEP))
    self._speed_offsets = np.zeros((self.num_worlds, self._cycle_steps))
    # The same for the turning rate: its per-step share of the directive term is
    # (0.25 of its squared error) too small for the imitation terms' pull towards the
    # reference's straight line (a trot asked 0.5 rad/s turned at 0.24), and a gait's yaw
    # swings within the cycle.
    self.cycle_turn_weight = float(config.cycle_turn_weight)
    self._turn_offsets = np.zeros((self.num_worlds, self._cycle_steps))
    # Cycles after a reset that the term leaves unscored: entering from another motion's
    # state, a template pressed to be at speed at once falls more often than one given a
    # cycle to come up to it.
    self._cycle_speed_grace_steps = round(float(config.cycle_speed_grace) * self._cycle_steps)
    # Starts from given states (qpos|qvel rows, e.g. `templates.entry_states`, what other
    # templates' own rollouts pass through): the entries a switch will hand this template.
    self.init_from_states = float(config.init_from_states)
    # Episodes whose speed is drawn from the outer tenths of the range: a stride-scaled
    # motion's end strides are the hardest to track, and a uniform draw gives them little.
    self.directive_edges = float(config.directive_edges)
    self.push_dv, self.push_interval = config.push_dv, config.push_interval
    self.push_duration = config.push_duration
    self.physics_steps_per_frame = round(CONTROL_TIMESTEP / PHYSICS_TIMESTEP)
    self.control_timestep = CONTROL_TIMESTEP

  def _build_physics(self, num_threads):
    """The character's model on a Floor, and its N worlds on the batched engine."""
    self._mjcf_physics, self._walker, self._arena = build_model(character=self.character)
    self._mjcf_physics.model.opt.timestep = PHYSICS_TIMESTEP
    self.model = self._mjcf_physics.model.ptr
    self.index = ModelIndex.from_physics(self._mjcf_physics, self._walker, self.character)
    self.total_mass = float(self.model.body_subtreemass[self.index.torso_body])
    if self._init_states is not None:
      width = self.model.nq + self.model.nv
      if (
        self._init_states.ndim != 2
        or self._init_states.shape[1] != width
        or not len(self._init_states)
      ):
        raise ValueError(
          f"init_states must be (K, nq + nv) = (K, {width}) qpos|qvel rows with K >= 1, "
          f"got shape {self._init_states.shape}"
        )
    self.physics = BatchedPhysics(
      self.model, self.num_worlds, self.physics_steps_per_frame, num_threads=num_threads
    )

  def _make_state(self, num_worlds):
    """Each world's phase, directive, previous action, episode clock, pushes and counts."""
    self.phase = np.zeros(num_worlds)
    self.directive = np.zeros((num_worlds, 2))
    self.previous_action = np.zeros((num_worlds, self.character.num_joints))
    self.episode_steps = np.zeros(num_worlds, dtype=np.int64)
    self._push_force = np.zeros((num_worlds, 3))
    self._push_steps_left = np.zeros(num_worlds, dtype=np.int64)
    self._xfrc = np.zeros((num_worlds, self.model.nbody, 6))
    self.divergence_count = 0
    # The last step's diverged worlds (already reset): what an evaluation must count as
    # failed, since the reset hides the divergence from every later step.
    self.diverged = np.zeros(num_worlds, dtype=bool)
    self.fall_count = 0
    # The character's fall_touch_sensors order (the dog's: torso, head, thigh, calf per leg).
    self.fall_touches = np.zeros((num_worlds, len(self.index.fall_touch)), dtype=bool)

  # ---- state capture, for switching controllers mid-motion --------------------------

  @property
  def state_size(self):
    return self.physics.state_size

  def get_state(self, worlds=None):
    return self.physics.get_state(worlds)

  def set_state(self, states, worlds=None, phase=None, directive=None):
    """Sets worlds' physics states exactly (and, optionally, their phase and directive)."""
    self.physics.set_state(states, worlds)
    self._remember_feet(slice(None) if worlds is None else worlds)
    index = np.arange(self.num_worlds) if worlds is None else worlds
    if phase is not None:
      self.phase[index] = motions.check_phase(phase)
    if directive is not None:
      self.directive[index] = directive

  # ---- TorchRL plumbing ----------------------------------------------------------------

  def _set_seed(self, seed):
    self._rng = np.random.default_rng(seed)
    return seed

  def _reference_state(self, phase, yaw, motion=None, speed=None):
    """Full physics states of `motion`'s reference (this env's by default) at `phase`."""
    qpos, qvel = reference_qpos_qvel(
      motion or self.motion, phase, yaw, self.index, self.model.qpos0, self.model.nv, speed
    )
    if self.init_noise > 0.0:
      count = len(qpos)
      joints = (count, self.character.num_joints)
      qpos[:, self.index.joint_qpos] += self._rng.normal(0.0, self.init_noise, joints)
      qvel[:, self.index.joint_qvel] += self._rng.normal(0.0, 10 * self.init_noise, joints)
      qvel[:, self.index.root_qvel] += self._rng.normal(0.0, 2 * self.init_noise, (count, 6))
    return self.physics.states_from(qpos, qvel)

  def reset_worlds(self, worlds, phase=None):
    """Reference state initialization of `worlds` at `phase` (random by default).

    A fraction `init_other_motions` of the worlds start instead in another motion's
    reference state at a random phase, and a fraction `init_from_states` in one of
    `init_states` (moved to the origin), while this template's clock starts at `phase`.
    """
    worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
    if len(worlds) == 0:
      return
    count = len(worlds)
    phase = self._rng.random(count) if phase is None else motions.check_phase(phase)
    phase = np.broadcast_to(phase, (count,)).astype(np.float64)
    yaw = self._rng.uniform(-np.pi, np.pi, count)
    low, high = directive_range(self.motion)
    self.directive[worlds] = self._rng.uniform(low, high, (count, 2))
    if self.directive_edges > 0.0:
      edge = np.flatnonzero(self._rng.random(count) < self.directive_edges)
      tenth = 0.1 * (high[0] - low[0]) * self._rng.random(len(edge))
      top = self._rng.random(len(edge)) < 0.5
      self.directive[worlds[edge], 0] = np.where(top, high[0] - tenth, low[0] + tenth)
    self.phase[worlds] = phase
    self.previous_action[worlds] = 0.0
    self.episode_steps[worlds] = 0
    self._push_steps_left[worlds] = 0
    self._speed_offsets[worlds] = 0.0
    self._turn_offsets[worlds] = 0.0
    states = self._reference_state(phase, yaw, speed=self.directive[worlds, 0])
    # One draw splits the worlds: the first init_other_motions of [0, 1) start in other
    # motions' references, the last init_from_states in given states (no draw when neither).
    if self.init_other_motions > 0.0 or self.init_from_states > 0.0:
      draw = self._rng.random(count)
    if self.init_from_states > 0.0:
      given = np.flatnonzero(draw >= 1.0 - self.init_from_states)
      rows = self._init_states[self._rng.integers(len(self._init_states), size=len(given))]
      qpos, qvel = rows[:, : self.model.nq].copy(), rows[:, self.model.nq :]
      qpos[:, self.index.root_qpos.start : self.index.root_qpos.start + 2] = 0.0
      states[given] = self.physics.states_from(qpos, qvel)
    if self.init_other_motions > 0.0:
      other = np.flatnonzero(draw < self.init_other_motions)
      choice = self._rng.integers(len(self._other_motions), size=len(other))
      for k, motion in enumerate(self._other_motions):
        chosen = other[choice == k]
        if len(chosen):
          speed = None
          if self.init_other_speeds:
            low, high = directive_range(motion)
            speed = self._rng.uniform(low[0], high[0], len(chosen))
          states[chosen] = self._reference_state(
            self._rng.random(len(chosen)), yaw[chosen], motion, speed
          )
    self.physics.set_state(states, worlds)
    self._remember_feet(worlds)

  def _observation(self):
    return observations.observe_batched(
      self.physics, self.index, self.previous_action, self.phase, self.directive
    )

  def _output(self, reward, terminated, truncated):
    n = self.num_worlds
    done = terminated | truncated
    return TensorDict(
      {
        "observation": torch.from_numpy(self._observation()),
        "phase": torch.from_numpy(self.phase.astype(np.float32)).reshape(n, 1),
        "reward": torch.from_numpy(reward.astype(np.float32)).reshape(n, 1),
        "done": torch.from_numpy(done).reshape(n, 1),
        "terminated": torch.from_numpy(terminated).reshape(n, 1),
        "truncated": torch.from_numpy(truncated).reshape(n, 1),
      },
      batch_size=self.batch_size,
      device=self.device,
    )

  def _reset(self, tensordict=None, **kwargs):
    if tensordict is not None and "_reset" in tensordict.keys():
      mask = tensordict.get("_reset").reshape(self.num_worlds).cpu().numpy()
      worlds = np.flatnonzero(mask)
    else:
      worlds = np.arange(self.num_worlds)
    self.reset_worlds(worlds)
    out = self._output(
      np.zeros(self.num_worlds), np.zeros(self.num_worlds, bool), np.zeros(self.num_worlds, bool)
    )
    out.exclude("reward", inplace=True)
    return out

  def _pushes(self):
    """Every `push_interval` s, a horizontal push changing the torso speed by push_dv."""
    if self.push_dv <= 0.0:
      return None
    steps_per_interval = max(1, round(self.push_interval / self.control_timestep))
    start = (self.episode_steps % steps_per_interval == steps_per_interval - 1) & (
      self._push_steps_left == 0
    )
    if np.any(start):
      angle = self._rng.uniform(-np.pi, np.pi, int(start.sum()))
      force = self.total_mass * self.push_dv / self.push_duration
      self._push_force[start] = force * np.stack(
        [np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1
      )
      self._push_steps_left[start] = max(1, round(self.push_duration / self.control_timestep))
    active = self._push_steps_left > 0
    self._xfrc[:, self.index.torso_body, :3] = self._push_force * active[:, None]
    self._push_steps_left[active] -= 1
    return self._xfrc

  def _step(self, tensordict):
    ctrl, pushes = self.begin_step(tensordict.get("action"))
    sensors, diverged = self.physics.step(ctrl, pushes)
    return self._output(*self.end_step(sensors, diverged))

  def begin_step(self, action):
    """The first half of a step: (ctrl, pushes) for `physics.step` from the (N, J) action.

    `_step` is `begin_step`, `physics.step`, `end_step`; a collector that steps the
    physics itself (`tmt_dmc.sim.collection`) calls the halves around it."""
    action = action.detach().cpu().numpy().astype(np.float64)
    action = np.clip(action, -1.0, 1.0)
    reference = self.motion.joint_angles(self.phase, self.directive[:, 0])
    ctrl = np.zeros((self.num_worlds, self.model.nu))
    ctrl[:, self.index.actuators] = np.clip(
      reference + self.action_scale * action, self.index.ctrl_low, self.index.ctrl_high
    )
    if self.smooth_weight > 0.0:
      self._action_change = action - self.previous_action
    self.previous_action = action
    return ctrl, self._pushes()

  def end_step(self, sensors, diverged):
    """The second half of a step, after `physics.step`: (reward, terminated, truncated),
    numpy (N,) arrays; the clocks advance and diverged worlds restart."""
    self.episode_steps += 1
    self.phase = (self.phase + self.control_timestep / self.motion.period) % 1.0

    # Per world, which non-foot bodies touched during the step: what a fall was.
    self.fall_touches = np.any(sensors[:, :, self.index.fall_touch] > 0.0, axis=1)
    fell = self.fall_touches.any(axis=1)
    torso_height = self.physics.qpos[:, self.index.root_qpos.start + 2]
    fell |= torso_height < self.character.min_torso_height
    fell &= ~diverged
    reward = rewards.imitation_reward(self)
    if self.contact_weight > 0.0:
      feet_down = np.any(sensors[:, :, self.index.foot_touch] > 0.0, axis=1)
      match = rewards.contact_match(self.motion, self.phase, feet_down, self.directive[:, 0])
      reward = (1.0 - self.contact_weight) * reward + self.contact_weight * match
    if self.slip_weight > 0.0:
      reward = self._mix_slip(reward, sensors)
    if self.smooth_weight > 0.0:
      term = rewards.action_smoothness_term(self._action_change)
      reward = (1.0 - self.smooth_weight) * reward + self.smooth_weight * term
    reward = self._mix_cycle_terms(reward)
    reward[diverged | fell] = 0.0
    truncated = (self.episode_steps >= self.max_episode_steps) | diverged
    self.divergence_count += int(diverged.sum())
    self.diverged = diverged
    self.fall_count += int(fell.sum())
    if np.any(diverged):
      # A diverged world restarts on its own; its `truncated` flag tells the learner.
      self.reset_worlds(np.flatnonzero(diverged))
    return reward, fell, truncated

  def _world_feet(self, worlds=slice(None)):
    qpos = self.physics.qpos[worlds]
    return rewards.foot_positions_in_world(
      qpos[:, self.index.root_qpos], qpos[:, self.index.joint_qpos], self.character.name
    )

  def _remember_feet(self, worlds=slice(None)):
    """Where the feet are now, for the next step's slip (after a reset or a set state)."""
    if self.slip_weight <= 0.0:
      return
    if self._previous_feet is None:
      self._previous_feet = self._world_feet()
    self._previous_feet[worlds] = self._world_feet(worlds)

  def _mix_slip(self, reward, sensors):
    """The reward with `slip_weight` of it given to `rewards.stance_slip_term`: the feet
    touching the ground where the reference's are down."""
    feet = self._world_feet()
    if self._previous_feet is None:
      self._previous_feet = feet
    touching = np.any(sensors[:, :, self.index.foot_touch] > 0.0, axis=1)
    stance = touching & self.motion.foot_contacts(self.phase, self.directive[:, 0])
    term = rewards.stance_slip_term(self._previous_feet, feet, stance, self.control_timestep)
    self._previous_feet = feet
    return (1.0 - self.slip_weight) * reward + self.slip_weight * term

  def _mix_cycle_terms(self, reward):
    """The reward with the cycle-mean speed and turning terms mixed in at their weights,
    once the grace cycles after a reset are over."""
    scored = self.episode_steps > self._cycle_speed_grace_steps
    root_qpos = self.physics.qpos[:, self.index.root_qpos]
    root_qvel = self.physics.qvel[:, self.index.root_qvel]
    if self.cycle_speed_weight > 0.0:
      offset = observations.forward_speed(root_qpos[:, 3:7], root_qvel) - (
        rewards.target_forward_speed(self.motion, self.phase, self.directive)
      )
      term = self._cycle_mean_term(self._speed_offsets, offset, "cycle_speed")
      mixed = (1.0 - self.cycle_speed_weight) * reward + self.cycle_speed_weight * term
      reward = np.where(scored, mixed, reward)
    if self.cycle_turn_weight > 0.0:
      offset = rewards.yaw_rate(root_qpos[:, 3:7], root_qvel) - self.directive[:, 1]
      term = self._cycle_mean_term(self._turn_offsets, offset, "cycle_turn")
      mixed = (1.0 - self.cycle_turn_weight) * reward + self.cycle_turn_weight * term
      reward = np.where(scored, mixed, reward)
    return reward

  def _cycle_mean_term(self, offsets, offset, scale):
    """(N,) exp(-k e^2), e the mean of `offset` (N,) over the last cycle (or the steps
    since the reset, when fewer), kept in `offsets` (N, cycle steps): a speed's target and
    the speed are averaged over the same steps, so a partial cycle is not biased."""
    offsets[np.arange(self.num_worlds), self.episode_steps % self._cycle_steps] = offset
    count = np.minimum(self.episode_steps, self._cycle_steps)
    mean = offsets.sum(axis=1) / np.maximum(count, 1)
    return np.exp(-rewards.SCALES[scale] * mean**2)

  def close(self, *, raise_if_closed=True):
    self.physics.close()
    super().close(raise_if_closed=raise_if_closed)


def reference_qpos_qvel(motion, phase, yaw, index, qpos0, nv, speed=None):
  """qpos and qvel (count, nq), (count, nv) of `motion`'s reference at `phase`, facing `yaw`.

  The root stands at the origin of the ground plane; `qpos0` fills what is not the
  walker's. `speed` (m/s, broadcastable to `phase`) picks the stride of a stride-scaled
  motion (its nominal cycle by default).
  """
  phase = np.atleast_1d(np.asarray(phase, dtype=np.float64))
  yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), phase.shape)
  if speed is not None:
    speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), phase.shape)
  reference = motion.state(phase, speed)
  count = len(phase)
  qpos = np.tile(qpos0, (count, 1))
  qvel = np.zeros((count, nv))
  pitch_quat = reference["root_orientation"]  # (count, 4), in the heading frame
  zero = np.zeros_like(yaw)
  yaw_quat = np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)
  quat = _quat_multiply(yaw_quat, pitch_quat)
  root = index.root_qpos
  qpos[:, root.start : root.start + 2] = 0.0
  qpos[:, root.start + 2] = reference["root_height"]
  qpos[:, root.start + 3 : root.stop] = quat
  qpos[:, index.joint_qpos] = reference["joint_angles"]
  velocity = observations.quat_rotate(yaw_quat, reference["root_velocity"])
  vel = index.root_qvel
  qvel[:, vel.start : vel.start + 3] = velocity
  # The motion gives angular velocity in its heading frame; a free joint's is in the body frame.
  angular_world = observations.quat_rotate(yaw_quat, reference["root_angular_velocity"])
  qvel[:, vel.start + 3 : vel.stop] = observations.quat_rotate_inverse(quat, angular_world)
  qvel[:, index.joint_qvel] = reference["joint_velocities"]
  return qpos, qvel


def _quat_multiply(a, b):
  aw, ax, ay, az = np.moveaxis(a, -1, 0)
  bw, bx, by, bz = np.moveaxis(b, -1, 0)
  return np.stack(
    [
      aw * bw - ax * bx - ay * by - az * bz,
      aw * bx + ax * bw + ay * bz - az * by,
      aw * by - ax * bz + ay * bw + az * bx,
      aw * bz + ax * by - ay * bx + az * bw,
    ],
    axis=-1,
  )
