"""Batched worlds that each follow one motion of a vocabulary, and can switch mid-motion.

This is the engine under the transition tensor's population and the unified controller:
world i tracks motion `active[i]` at phase `phase[i]` under `directive[i]`; a switch
changes its motion and phase while the physics carries on from the very state the
source controller left, which is what creates TMT's novel transitions. Stepping, the
residual action mapping, observations, rewards and the fall test are the training
environment's (`BatchedQuadrupedEnv`), so a template acts here exactly as it learned.
"""

import numpy as np

from tmt_dmc import characters, utils
from tmt_dmc import motions as motion_library
from tmt_dmc.sim import observations, rewards
from tmt_dmc.sim.env import (
  CONTROL_TIMESTEP,
  PHYSICS_TIMESTEP,
  directive_range,
  reference_qpos_qvel,
)
from tmt_dmc.sim.physics import BatchedPhysics, ModelIndex, build_model


class SwitchingWorlds:
  """N worlds over a motion vocabulary, stepped a control period at a time (numpy API)."""

  def __init__(self, vocabulary, num_worlds, num_threads=None, seed=0, action_scale=0.4):
    if isinstance(vocabulary, str):
      vocabulary = (vocabulary,)
    self.motions = tuple(motion_library.get(m) if isinstance(m, str) else m for m in vocabulary)
    self.names = tuple(m.name for m in self.motions)
    if not self.names:
      raise ValueError("SwitchingWorlds needs a vocabulary of at least one motion; got none")
    if len(set(self.names)) != len(self.names):
      raise ValueError(f"the vocabulary repeats a motion: {self.names}")
    found = sorted({m.character for m in self.motions})
    if len(found) != 1:
      raise ValueError(f"a vocabulary's motions need one character; {self.names} have {found}")
    self.character = characters.get(found[0])
    self.num_worlds = utils.check_count("num_worlds", num_worlds)
    self.action_scale = float(action_scale)
    self.control_timestep = CONTROL_TIMESTEP
    self.physics_timestep = PHYSICS_TIMESTEP
    mjcf_physics, walker, _ = build_model(character=self.character)
    mjcf_physics.model.opt.timestep = PHYSICS_TIMESTEP
    self._mjcf_physics = mjcf_physics
    self.model = mjcf_physics.model.ptr
    self.index = ModelIndex.from_physics(mjcf_physics, walker, self.character)
    substeps = round(CONTROL_TIMESTEP / PHYSICS_TIMESTEP)
    self.physics = BatchedPhysics(self.model, self.num_worlds, substeps, num_threads=num_threads)
    self.periods = np.array([m.period for m in self.motions])
    self.active = np.zeros(self.num_worlds, dtype=np.int64)
    self.phase = np.zeros(self.num_worlds)
    self.directive = np.zeros((self.num_worlds, 2))
    self.previous_action = np.zeros((self.num_worlds, self.character.num_joints))
    self.rng = np.random.default_rng(seed)

  def motion_id(self, name):
    if name not in self.names:
      raise ValueError(f"unknown motion {name!r}; this vocabulary has {', '.join(self.names)}")
    return self.names.index(name)

  def close(self):
    self.physics.close()

  def _checked(self, worlds, motion_ids):
    """(worlds, motion ids) as int arrays of one shape, or ValueError naming the bad ones:
    an id outside the vocabulary would index an unset row (or, negative, the last motion)."""
    worlds = np.asarray(worlds).reshape(-1)
    ids = np.asarray(motion_ids)
    for name, values, count in (("worlds", worlds, self.num_worlds), ("motion ids", ids, None)):
      count = len(self.names) if count is None else count
      whole = values.dtype.kind in "iu" or (
        values.dtype.kind == "f" and np.all(np.isfinite(values) & (values == np.round(values)))
      )
      bad = values[(values < 0) | (values >= count)] if whole else values
      if not whole or bad.size:
        of = f"this vocabulary's {self.names}" if name == "motion ids" else "the worlds"
        raise ValueError(
          f"{name} must be integers in 0..{count - 1} (of {of}); got {np.unique(bad)[:5].tolist()}"
        )
    worlds = worlds.astype(np.int64)
    return worlds, np.broadcast_to(ids.astype(np.int64), worlds.shape)

  # ---- per-motion helpers -----------------------------------------------------------

  def groups(self, worlds=None):
    """(motion id, motion, world indices) for every motion with worlds."""
    worlds = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds)
    active = self.active[worlds]
    for k, motion in enumerate(self.motions):
      chosen = worlds[active == k]
      if len(chosen):
        yield k, motion, chosen

  def reference_joint_angles(self, phase=None):
    phase = self.phase if phase is None else phase
    out = np.empty((self.num_worlds, self.character.num_joints))
    for _, motion, worlds in self.groups():
      out[worlds] = motion.joint_angles(phase[worlds], self.directive[worlds, 0])
    return out

  def random_directive(self, motion_ids):
    out = np.zeros((len(motion_ids), 2))
    for k, motion in enumerate(self.motions):
      chosen = motion_ids == k
      low, high = directive_range(motion)
      out[chosen] = self.rng.uniform(low, high, (int(chosen.sum()), 2))
    return out

  # ---- starting and switching --------------------------------------------------------

  def reset_to_reference(self, worlds, motion_ids, phases, directive=None, noise=0.0):
    """Puts `worlds` in the reference state of their motion at `phases` (random yaw)."""
    worlds, motion_ids = self._checked(worlds, motion_ids)
    phases = np.broadcast_to(motion_library.check_phase(phases), worlds.shape)
    utils.check_finite("noise", noise, low=0.0)
    states = np.empty((len(worlds), self.physics.state_size))
    yaw = self.rng.uniform(-np.pi, np.pi, len(worlds))
    # The directive first: a stride-scaled motion's reference state depends on its speed.
    if directive is None:
      directive = self.random_directive(motion_ids)
    directive = np.broadcast_to(np.asarray(directive, dtype=np.float64), (len(worlds), 2))
    if not np.all(np.isfinite(directive)):
      raise ValueError(f"directive must be finite (speed m/s, turn rad/s); got {directive[:3]}")
    for k, motion in enumerate(self.motions):
      chosen = np.flatnonzero(motion_ids == k)
      if not len(chosen):
        continue
      qpos, qvel = reference_qpos_qvel(
        motion,
        phases[chosen],
        yaw[chosen],
        self.index,
        self.model.qpos0,
        self.model.nv,
        directive[chosen, 0],
      )
      if noise > 0.0:
        joints = (len(chosen), self.character.num_joints)
        qpos[:, self.index.joint_qpos] += self.rng.normal(0.0, noise, joints)
        qvel[:, self.index.joint_qvel] += self.rng.normal(0.0, 10 * noise, joints)
      states[chosen] = self.physics.states_from(qpos, qvel)
    self.physics.set_state(states, worlds)
    self.active[worlds] = motion_ids
    self.phase[worlds] = phases
    self.previous_action[worlds] = 0.0
    self.directive[worlds] = directive

  def switch(self, worlds, motion_ids, phases, directive=None):
    """Hands `worlds` to another motion's controller at `phases`; the physics carries on."""
    worlds, motion_ids = self._checked(worlds, motion_ids)
    self.active[worlds] = motion_ids
    self.phase[worlds] = motion_library.check_phase(np.broadcast_to(phases, worlds.shape))
    if directive is not None:
      if not np.all(np.isfinite(np.asarray(directive, dtype=np.float64))):
        raise ValueError(f"directive must be finite (speed m/s, turn rad/s); got {directive}")
      self.directive[worlds] = directive

  # ---- stepping ------------------------------------------------------------------------

  def observe(self):
    return observations.observe_batched(
      self.physics, self.index, self.previous_action, self.phase, self.directive
    )

  def step(self, action, xfrc_applied=None, measure="reward"):
    """One control period for every world under residual `action` (N, J).

    Returns a dict of (N,) arrays: `fell`, `diverged`, `effort` (sum over substeps and
    joints of |torque| dt, N m s), `contacts` (N, F), and what `measure` asks for.
    "reward": `reward` (the imitation reward), `control_reward` (its directive term, in
    [0, 1]) and `pose_error` (RMS joint error to the reference, rad); "transition":
    `control_reward` and `pose_error` (what a transition's outcome needs); "none":
    neither (a warm-up, where only falls count).
    """
    if measure not in ("reward", "transition", "none"):
      raise ValueError(f"measure must be 'reward', 'transition' or 'none'; got {measure!r}")
    action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    ctrl = np.zeros((self.num_worlds, self.model.nu))
    ctrl[:, self.index.actuators] = np.clip(
      self.reference_joint_angles() + self.action_scale * action,
      self.index.ctrl_low,
      self.index.ctrl_high,
    )
    sensors, diverged = self.physics.step(ctrl, xfrc_applied)
    self.previous_action = action
    self.phase = (self.phase + self.control_timestep / self.periods[self.active]) % 1.0
    index = self.index
    fell = np.any(sensors[:, :, index.fall_touch] > 0.0, axis=(1, 2))
    fell |= self.physics.qpos[:, index.root_qpos.start + 2] < self.character.min_torso_height
    fell &= ~diverged
    effort = np.abs(sensors[:, :, index.actuator_force]).sum(axis=(1, 2))
    effort *= self.physics_timestep
    result = {
      "fell": fell,
      "diverged": diverged,
      "effort": effort,
      "contacts": self.physics.sensordata[:, index.foot_touch] > 0.0,
    }
    if measure == "none":
      return result
    qpos, qvel = self.physics.qpos, self.physics.qvel
    root_qpos, root_qvel = qpos[:, index.root_qpos], qvel[:, index.root_qvel]
    joint_qpos = qpos[:, index.joint_qpos]
    control_reward = np.zeros(self.num_worlds)
    pose_error = np.zeros(self.num_worlds)
    reward = np.zeros(self.num_worlds) if measure == "reward" else None
    for _, motion, worlds in self.groups():
      phase, directive = self.phase[worlds], self.directive[worlds]
      if measure == "reward":
        terms = rewards.imitation_terms(
          motion,
          phase,
          directive,
          root_qpos[worlds],
          root_qvel[worlds],
          joint_qpos[worlds],
          qvel[worlds][:, index.joint_qvel],
        )
        reward[worlds] = sum(rewards.WEIGHTS[name] * value for name, value in terms.items())
        control_reward[worlds] = terms["directive"]
      else:
        control_reward[worlds] = rewards.directive_term(
          motion, phase, directive, root_qpos[worlds], root_qvel[worlds]
        )
      reference = motion.joint_angles(phase, directive[:, 0])
      pose_error[worlds] = np.sqrt(np.mean((joint_qpos[worlds] - reference) ** 2, axis=-1))
    result["control_reward"] = control_reward
    result["pose_error"] = pose_error
    if measure == "reward":
      result["reward"] = reward
    return result
