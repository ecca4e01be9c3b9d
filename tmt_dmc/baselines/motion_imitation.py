"""Motion Imitation baseline: ONE policy imitating a stitched clip of the whole vocabulary.

The paper's first baseline (after DeepMimic's multi-clip policies): instead of templates
and a tensor, a single policy is trained to imitate one reference that holds every motion
of the vocabulary and the transitions between them, conditioned on the requested motion.

The stitched reference (`StitchedReference`) is built kinematically from the motion
cycles, per world and on the fly: a world plays whole cycles of its motion; when another
motion is requested, the reference moves to it at the end of the current cycle (the
source's phase wrapping to 0), entering the destination at the phase whose pose is
nearest the source's phase-0 pose (`entry_phases`), and cross-fades the reference over
`fade_s` (smoothstep weights; joint angles, velocities, feet and root height blended
linearly, the torso orientation by normalized quaternion blending). In training, requests
come at random times (every 1-3 s after the last transition ended) to random motions,
so the clip is a random sequence of a few cycles of each motion with the transitions
between them. Away from the seams the stitched reference *is* each motion's reference.

In `SwitchingWorlds` the world's active label (whose reference `pose_error` and the
evaluation's stability test read) moves to the destination halfway through the
cross-fade, at the destination's current phase of the stitched clock; the policy's
residual actions are relative to the stitched pose, handed to the world as a residual
relative to the label's reference (so the world's [-1, 1] clip bounds it by half the
seam's pose gap at most). Evaluation drives the reference exactly as training does.

The policy sees the world's observation (its phase and directive are the active label's)
with one-hot codes of the label's motion and of the requested motion, and the
cross-fade's progress (0 outside fades). The motion label is needed besides the request:
while a request waits for the cycle to end, the policy still plays the source.

Cost when the vocabulary grows: the one-hot codes (and so the network's input) grow with
the vocabulary, so the policy is re-trained FROM SCRATCH for each vocabulary step; the
cumulative cost is the sum of every step's training (samples and wall-clock hours), no
templates.
"""

import numpy as np

from tmt_dmc import characters
from tmt_dmc import motions as motion_library
from tmt_dmc.baselines import common
from tmt_dmc.sim import observations, rewards
from tmt_dmc.templates import checkpoint, networks

STRATEGY = "imitation"
FADE_S = 0.25


def entry_phases(vocabulary_motions):
  """entry[m, n]: the phase of n whose pose is nearest m's phase-0 pose (n's entry from m)."""
  count = len(vocabulary_motions)
  entry = np.zeros((count, count))
  for m, source in enumerate(vocabulary_motions):
    start = source.joint_angles(np.zeros(1))
    for n, destination in enumerate(vocabulary_motions):
      entry[m, n] = 0.0 if m == n else common.nearest_phase(destination, start)[0]
  return entry


def smoothstep(x):
  x = np.clip(x, 0.0, 1.0)
  return x * x * (3.0 - 2.0 * x)


class _Reference:
  """Precomputed reference quantities with the `Motion` interface `imitation_terms` reads.

  The directive's target speed follows the reference's speed profile (see
  `rewards.target_forward_speed`, linear in the directive's speed): `root_velocity`
  carries the stitched profile, the target speed per unit of directive speed, and
  `speed` is 1, so the target is the profile times the directive's speed; its vertical
  component is the reference's vertical velocity (the root term's).
  """

  speed = 1.0

  def __init__(self, state, character):
    self._state = state
    self.character = character  # the worlds' character's name, as a `Motion` has

  # `speed` is accepted and ignored: the stitched reference is already per world.
  def joint_angles(self, phase, speed=None):
    return self._state["joint_angles"]

  def joint_velocities(self, phase, speed=None):
    return self._state["joint_velocities"]

  def foot_positions(self, phase, speed=None):
    return self._state["foot_positions"]

  def root_orientation(self, phase, speed=None):
    return self._state["root_orientation"]

  def root_height(self, phase, speed=None):
    return self._state["root_height"]

  def root_velocity(self, phase, speed=None):
    profile = self._state["speed_profile"]
    vertical = self._state["vertical_velocity"]
    return np.stack([profile, np.zeros_like(profile), vertical], axis=-1)

  def mean_speed(self, speed=None):
    return self.speed

  def state(self, phase, speed=None):
    return {
      "joint_angles": self.joint_angles(phase),
      "joint_velocities": self.joint_velocities(phase),
      "foot_positions": self.foot_positions(phase),
      "root_orientation": self.root_orientation(phase),
      "root_height": self.root_height(phase),
      "root_velocity": self.root_velocity(phase),
    }


def speed_profile(motion, phase, speed):
  """Target forward speed per unit of directive speed at `phase`, on the stride the
  directive's `speed` selects (the reward's: a stride family's strides need not scale
  with the speed, a recorded one's do not)."""
  phase = np.asarray(phase)
  speed = np.broadcast_to(np.asarray(speed, float), phase.shape)
  if motion.speed <= 0.0:
    return np.ones(len(phase))  # in place: the target is the directive's speed, 0
  positive = np.maximum(speed, 1e-6)
  directive = np.stack([positive, np.zeros_like(positive)], axis=-1)
  return rewards.target_forward_speed(motion, phase, directive) / positive


class StitchedReference:
  """Per-world stitched reference over a vocabulary, and the imitation policy's core.

  State per world: `motion` (the reference motion, the destination as soon as a seam is
  reached), its `phase` and `speed` (its directive's forward speed, which picks a stride
  family's stride, as the templates' reward does); during a cross-fade, `fade_from`,
  `fade_phase` and `fade_speed` (the source, still running) and `fade_elapsed` (s since the
  source's cycle ended; inf when none). `pending` maps a world to its requested
  (destination, directive), until the seam.
  """

  def __init__(self, vocabulary, num_worlds=None, fade_s=FADE_S, action_scale=0.4):
    self.motions = tuple(motion_library.get(m) for m in vocabulary)
    self.names = tuple(vocabulary)
    self.character = characters.get(self.motions[0].character)
    self.count = len(self.motions)
    self.periods = np.array([m.period for m in self.motions])
    self.entry = entry_phases(self.motions)
    self.fade_s = float(fade_s)
    self.action_scale = float(action_scale)
    self.pending = {}
    self.num_worlds = 0
    if num_worlds:
      self._allocate(num_worlds)

  def _allocate(self, num_worlds):
    self.num_worlds = num_worlds
    self.motion = np.zeros(num_worlds, dtype=np.int64)
    self.phase = np.zeros(num_worlds)
    self.speed = np.zeros(num_worlds)
    self.fade_speed = np.zeros(num_worlds)
    self.fade_from = np.zeros(num_worlds, dtype=np.int64)
    self.fade_phase = np.zeros(num_worlds)
    self.fade_elapsed = np.full(num_worlds, np.inf)
    self.fade_directive = np.zeros((num_worlds, 2))
    self.label_moved = np.ones(num_worlds, dtype=bool)

  # ---- the core interface ---------------------------------------------------------------

  def observation_shapes(self):
    return {"observation": (observation_size(self.count, self.character),)}

  def fading(self):
    return np.isfinite(self.fade_elapsed)

  def busy(self, worlds):
    busy = self.fading()
    busy[list(self.pending)] = True
    return busy

  def requested(self, worlds):
    out = self.motion.copy()
    for world, (destination, _) in self.pending.items():
      out[world] = destination
    return out

  def reset(self, worlds, index):
    """Starts `index` afresh from the worlds' own motion and phase (no fade, no request)."""
    if self.num_worlds != worlds.num_worlds:
      self._allocate(worlds.num_worlds)
    index = np.asarray(index, dtype=np.int64)
    self.motion[index] = worlds.active[index]
    self.phase[index] = worlds.phase[index]
    self.speed[index] = worlds.directive[index, 0]
    self.fade_elapsed[index] = np.inf
    self.label_moved[index] = True
    for world in index:
      self.pending.pop(int(world), None)

  def request(self, worlds, index, destination, directives):
    for world, directive in zip(np.asarray(index), directives, strict=True):
      world = int(world)
      if self.motion[world] == destination:
        # Already playing it (or fading into it): only the directive changes.
        if self.label_moved[world]:
          worlds.directive[world] = directive
        else:
          self.fade_directive[world] = directive
        self.speed[world] = directive[0]
        self.pending.pop(world, None)
      else:
        self.pending[world] = (int(destination), np.asarray(directive, dtype=np.float64))

  def after_step(self, worlds, index):
    """Advances the stitched clock of `index` by one control step: seams and fades."""
    if len(index) == 0:
      return
    dt = worlds.control_timestep
    index = np.asarray(index, dtype=np.int64)
    fading = index[self.fading()[index]]
    self.fade_phase[fading] = (
      self.fade_phase[fading] + dt / self.periods[self.fade_from[fading]]
    ) % 1.0
    self.fade_elapsed[fading] += dt
    advanced = self.phase[index] + dt / self.periods[self.motion[index]]
    wrapped = index[advanced >= 1.0]
    self.phase[index] = advanced % 1.0
    # Where the label is the reference's motion, the world's own phase is the clock (the
    # same arithmetic; copied so that the two never drift apart by rounding).
    labelled = index[worlds.active[index] == self.motion[index]]
    self.phase[labelled] = worlds.phase[labelled]
    self.speed[labelled] = worlds.directive[labelled, 0]
    for world in wrapped:
      world = int(world)
      if world not in self.pending or np.isfinite(self.fade_elapsed[world]):
        continue
      destination, directive = self.pending.pop(world)
      if destination == self.motion[world]:
        continue
      source = int(self.motion[world])
      since_boundary = self.phase[world] * self.periods[source]
      self.fade_from[world] = source
      self.fade_phase[world] = self.phase[world]
      self.fade_elapsed[world] = since_boundary
      self.fade_directive[world] = directive
      self.fade_speed[world] = self.speed[world]
      self.speed[world] = directive[0]
      self.motion[world] = destination
      self.phase[world] = (
        self.entry[source, destination] + since_boundary / self.periods[destination]
      ) % 1.0
      self.label_moved[world] = False
    # Halfway through a fade the world's label moves to the destination, at its phase.
    halfway = index[~self.label_moved[index] & (self.fade_elapsed[index] >= 0.5 * self.fade_s)]
    for world in halfway:
      worlds.switch([world], self.motion[world], self.phase[world], self.fade_directive[world])
    self.label_moved[halfway] = True
    done = index[self.fade_elapsed[index] >= self.fade_s]
    self.fade_elapsed[done] = np.inf

  def blend(self):
    """Cross-fade weight of the destination per world (1 outside fades)."""
    return np.where(self.fading(), smoothstep(self.fade_elapsed / self.fade_s), 1.0)

  def reference(self, index=None):
    """The stitched reference of worlds `index` now: a dict like `Motion.state`'s."""
    index = np.arange(self.num_worlds) if index is None else np.asarray(index)
    out = {}
    joints, feet = self.character.num_joints, self.character.num_feet
    for key, shape in (
      ("joint_angles", (joints,)),
      ("joint_velocities", (joints,)),
      ("foot_positions", (feet, 3)),
      ("root_orientation", (4,)),
      ("root_height", ()),
      ("foot_contacts", (feet,)),
      ("speed_profile", ()),
      ("vertical_velocity", ()),
    ):
      out[key] = np.zeros((len(index), *shape), dtype=bool if key == "foot_contacts" else float)
    beta = self.blend()[index]
    for k, motion in enumerate(self.motions):
      chosen = np.flatnonzero(self.motion[index] == k)
      if len(chosen):
        phase, speed = self.phase[index[chosen]], self.speed[index[chosen]]
        state = motion.state(phase, speed)
        state["speed_profile"] = speed_profile(motion, phase, speed)
        state["vertical_velocity"] = state["root_velocity"][:, 2]
        for key in out:
          out[key][chosen] = state[key]
    fading = np.flatnonzero(self.fading()[index])
    for k, motion in enumerate(self.motions):
      chosen = fading[self.fade_from[index[fading]] == k]
      if not len(chosen):
        continue
      phase, speed = self.fade_phase[index[chosen]], self.fade_speed[index[chosen]]
      source = motion.state(phase, speed)
      source["speed_profile"] = speed_profile(motion, phase, speed)
      source["vertical_velocity"] = source["root_velocity"][:, 2]
      weight = beta[chosen]
      blended = ("joint_angles", "joint_velocities", "foot_positions", "root_height")
      for key in (*blended, "speed_profile", "vertical_velocity"):
        w = weight.reshape(-1, *([1] * (out[key].ndim - 1)))
        out[key][chosen] = (1.0 - w) * source[key] + w * out[key][chosen]
      quat_source = source["root_orientation"]
      quat = out["root_orientation"][chosen]
      sign = np.sign(np.sum(quat_source * quat, axis=-1, keepdims=True))
      sign[sign == 0] = 1.0
      mixed = (1.0 - weight[:, None]) * quat_source * sign + weight[:, None] * quat
      out["root_orientation"][chosen] = mixed / np.linalg.norm(mixed, axis=-1, keepdims=True)
      out["foot_contacts"][chosen] = np.where(
        weight[:, None] < 0.5, source["foot_contacts"], out["foot_contacts"][chosen]
      )
    return out

  def observe(self, worlds):
    base = worlds.observe()
    requested = self.requested(worlds)
    progress = np.where(self.fading(), self.blend(), 0.0).astype(np.float32)
    observation = np.concatenate(
      [
        base,
        common.one_hot(worlds.active, self.count),
        common.one_hot(requested, self.count),
        progress[:, None],
      ],
      axis=1,
    )
    return {"observation": observation}

  def world_action(self, worlds, action):
    """The policy's residual over the stitched pose, as a residual over the label's reference."""
    stitched = self.reference()["joint_angles"]
    label = worlds.reference_joint_angles()
    return np.asarray(action, dtype=np.float64) + (stitched - label) / self.action_scale

  def reward(self, worlds, result):
    """The imitation reward (the templates' terms and weights) against the stitched reference."""
    index = worlds.index
    qpos, qvel = worlds.physics.qpos, worlds.physics.qvel
    terms = rewards.imitation_terms(
      _Reference(self.reference(), worlds.character.name),
      None,
      worlds.directive,
      qpos[:, index.root_qpos],
      qvel[:, index.root_qvel],
      qpos[:, index.joint_qpos],
      qvel[:, index.joint_qvel],
    )
    return sum(rewards.WEIGHTS[name] * value for name, value in terms.items())


def observation_size(count, character=characters.DEFAULT):
  """The policy's input: the character's observation, two one-hots and the blend."""
  return observations.layout(character).size + 2 * count + 1


def motion_hashes(vocabulary):
  """The reference motions' content hashes: a policy is only valid for these references."""
  return {m: checkpoint.motion_hash(motion_library.get(m)) for m in vocabulary}


def default_config(vocabulary, **overrides):
  config = {
    **common.PPO_DEFAULTS,
    "strategy": STRATEGY,
    "vocabulary": list(vocabulary),
    "motion_hashes": motion_hashes(vocabulary),
    "fade_s": FADE_S,
    "observation_size": observation_size(len(vocabulary), common.character_of(vocabulary)),
  }
  config.update(overrides)
  vocabulary = config["vocabulary"]
  if config["observation_size"] != observation_size(
    len(vocabulary), common.character_of(vocabulary)
  ):
    raise ValueError("observation_size follows from the vocabulary; do not override it")
  return config


def make_networks(config):
  """(actor, critic, normalizer): the templates' networks, on the longer observation."""
  return networks.make_networks(
    config["observation_size"], action_size=common.num_joints(config), hidden=config["hidden"]
  )


def make_core(config):
  return StitchedReference(
    config["vocabulary"], fade_s=config["fade_s"], action_scale=config["action_scale"]
  )


def train(
  vocabulary,
  run_dir,
  budget_hours,
  budget_frames=None,
  progress=True,
  label=None,
  snapshots=(),
  **overrides,
):
  """Trains (or resumes, or reuses) the imitation policy of `vocabulary` from scratch."""
  vocabulary = common.check_vocabulary(vocabulary)
  config = default_config(vocabulary, **overrides)
  return common.train_policy(
    config,
    run_dir,
    lambda: make_core(config),
    make_networks,
    budget_hours,
    budget_frames=budget_frames,
    progress=progress,
    label=label,
    snapshots=snapshots,
  )


def controller(payload, seed=0):
  """The trained policy as a controller for `evaluate_pairs` (UnifiedController interface)."""
  config = payload["config"]
  if config["motion_hashes"] != motion_hashes(config["vocabulary"]):
    raise ValueError("this imitation policy was trained on other reference motions; retrain it")
  actor, critic, _ = make_networks(config)
  actor.load_state_dict(payload["actor"])
  critic.load_state_dict(payload["critic"])
  actor.eval()
  return common.PolicyController(make_core(config), common.deterministic_policy(actor), seed=seed)
