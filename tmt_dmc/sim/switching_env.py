"""`SwitchingWorldsEnv`: the switching worlds as a batched TorchRL environment.

`SwitchingWorlds` (numpy) is the engine under the unified controller; this wraps it as an
`EnvBase` of `batch_size=[num_worlds]`, so a TorchRL `rollout` or collector can run the
unified controller (`UnifiedController.policy_module(env)`) or any other policy over it.

Per world it observes `observation` (the templates' observation vector), `motion` (the
active motion's index in `env.names`), `phase` and `directive` (forward speed m/s, turning
rate rad/s). The action is the active template's residual joint targets in [-1, 1]^J; the
reward is the imitation reward of the active motion; a fall terminates the world, a
diverged physics or the episode's end (`max_episode_steps`) truncates it. A partial reset
(TorchRL's `_reset` mask) puts those worlds back on `start_motion`'s reference at a random
phase and directive, and tells every `reset_listeners` callable their indices.
"""

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from tmt_dmc import utils
from tmt_dmc.sim import observations
from tmt_dmc.sim.switching import SwitchingWorlds


class SwitchingWorldsEnv(EnvBase):
  """N switching worlds over `vocabulary` (motion names), as one batched TorchRL env.

  Args:
    vocabulary: motion names (or motions) the worlds may follow.
    num_worlds: the batch size.
    start_motion: the motion every (re)set world starts in (default: the first).
    max_episode_steps: control steps before a world is truncated (400: 10 s).
    seed: the seed of starts and directives.
    num_threads: the physics threads (default: `BatchedPhysics`'s).
  """

  def __init__(
    self,
    vocabulary,
    num_worlds,
    start_motion=None,
    max_episode_steps=400,
    seed=0,
    num_threads=None,
  ):
    super().__init__(batch_size=torch.Size([utils.check_count("num_worlds", num_worlds)]))
    self.worlds = SwitchingWorlds(vocabulary, num_worlds, num_threads=num_threads, seed=seed)
    self.names = self.worlds.names
    self.num_worlds = num_worlds
    self.start_motion = self.names[0] if start_motion is None else start_motion
    self._start_id = self.worlds.motion_id(self.start_motion)
    self.max_episode_steps = utils.check_count("max_episode_steps", max_episode_steps)
    self.episode_steps = np.zeros(num_worlds, dtype=np.int64)
    # Callables told the indices of reset worlds (a controller drops their requests).
    self.reset_listeners = []
    size = observations.layout(self.worlds.character).size
    joints = self.worlds.character.num_joints
    n = num_worlds
    self.observation_spec = Composite(
      observation=Unbounded(shape=(n, size), dtype=torch.float32),
      motion=Categorical(len(self.names), shape=(n, 1), dtype=torch.int64),
      phase=Bounded(low=0.0, high=1.0, shape=(n, 1), dtype=torch.float32),
      directive=Unbounded(shape=(n, 2), dtype=torch.float32),
      shape=(n,),
    )
    self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, joints), dtype=torch.float32)
    self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32)
    flag = Categorical(2, shape=(n, 1), dtype=torch.bool)
    self.done_spec = Composite(
      done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(n,)
    )

  def _set_seed(self, seed):
    self.worlds.rng = np.random.default_rng(seed)
    return seed

  def reset_worlds(self, worlds):
    """Puts `worlds` on the start motion's reference at random phases and directives."""
    worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
    if not len(worlds):
      return
    phases = self.worlds.rng.random(len(worlds))
    self.worlds.reset_to_reference(worlds, self._start_id, phases)
    self.episode_steps[worlds] = 0
    for listener in self.reset_listeners:
      listener(worlds)

  def _output(self, reward=None, terminated=None, truncated=None):
    n = self.num_worlds
    terminated = np.zeros(n, bool) if terminated is None else terminated
    truncated = np.zeros(n, bool) if truncated is None else truncated
    out = {
      "observation": torch.from_numpy(self.worlds.observe().astype(np.float32)),
      "motion": torch.from_numpy(self.worlds.active.copy()).reshape(n, 1),
      "phase": torch.from_numpy(self.worlds.phase.astype(np.float32)).reshape(n, 1),
      "directive": torch.from_numpy(self.worlds.directive.astype(np.float32)),
      "done": torch.from_numpy(terminated | truncated).reshape(n, 1),
      "terminated": torch.from_numpy(terminated).reshape(n, 1),
      "truncated": torch.from_numpy(truncated).reshape(n, 1),
    }
    if reward is not None:
      out["reward"] = torch.from_numpy(reward.astype(np.float32)).reshape(n, 1)
    return TensorDict(out, batch_size=self.batch_size, device=self.device)

  def _reset(self, tensordict=None, **kwargs):
    if tensordict is not None and "_reset" in tensordict.keys():
      worlds = np.flatnonzero(tensordict.get("_reset").reshape(self.num_worlds).cpu().numpy())
    else:
      worlds = np.arange(self.num_worlds)
    self.reset_worlds(worlds)
    return self._output()

  def _step(self, tensordict):
    action = tensordict.get("action").detach().cpu().numpy().astype(np.float64)
    result = self.worlds.step(action, measure="reward")
    self.episode_steps += 1
    diverged = result["diverged"]
    reward = np.where(result["fell"] | diverged, 0.0, result["reward"])
    truncated = (self.episode_steps >= self.max_episode_steps) | diverged
    if np.any(diverged):
      # A diverged world's state is garbage: restart it now; `truncated` tells the caller.
      self.reset_worlds(np.flatnonzero(diverged))
    return self._output(reward, result["fell"], truncated)

  def close(self, *, raise_if_closed=True):
    self.worlds.close()
    super().close(raise_if_closed=raise_if_closed)
