"""The unified controller as a policy: a TorchRL module and a `policy(time_step)` callable.

`torchrl_policy(controller, env)` (or `controller.policy_module(env)`) is a
`TensorDictModule` reading `observation` and writing `action`, which `env.rollout(...)` or a
collector runs over a `SwitchingWorldsEnv`: each call fires the controller's due switches
in the env's worlds and returns every world's action from its active template. Requests are
made on the controller between rollouts (`controller.request(env.worlds, worlds, motion)`),
or scheduled on the module (`schedule=[(step, worlds, motion), ...]`, steps counted in the
module's calls). A world the env resets (a fall, the episode's end) loses its requests.

`ComposerPolicy(controller, env)` (or `controller.composer_policy(env)`) is the same for one
Composer world: `policy(time_step) -> action`, what `dm_control.viewer.launch(env, policy)`
and plain Composer loops call. A first time step (a new episode) drops old requests.
"""

import numpy as np
import torch
from tensordict.nn import TensorDictModule


class _UnifiedActions(torch.nn.Module):
  """observation (N, SIZE) -> the controller's actions (N, J) for the env's worlds."""

  def __init__(self, controller, env, schedule=()):
    super().__init__()
    self.controller = controller
    self.env = env
    self.calls = 0
    self.schedule = {}
    for entry in schedule:
      self.add_request(*entry)
    env.reset_listeners.append(controller.forget_worlds)

  def add_request(self, step, worlds, motion, directive=None):
    """Requests `motion` for `worlds` at the module's `step`-th call (0: the first)."""
    if motion not in self.env.names:
      raise ValueError(f"unknown motion {motion!r}; the env has {', '.join(self.env.names)}")
    if int(step) < 0:
      raise ValueError(f"a scheduled request's step is a call count >= 0; got {step}")
    self.schedule.setdefault(int(step), []).append((worlds, motion, directive))

  def forward(self, observation):
    for worlds, motion, directive in self.schedule.pop(self.calls, ()):
      self.controller.request(self.env.worlds, worlds, motion, directive)
    self.calls += 1
    actions = self.controller.act(self.env.worlds)
    return torch.as_tensor(actions, dtype=observation.dtype, device=observation.device)


def torchrl_policy(controller, env, schedule=()):
  """A `TensorDictModule` (observation -> action) of `controller` over `env`'s worlds.

  env: a `SwitchingWorldsEnv` whose vocabulary has a template for every motion.
  schedule: (step, worlds, motion) or (step, worlds, motion, directive) requests, made
  at the module's step-th call; more with `module.module.add_request(...)`.
  """
  missing = [name for name in env.names if name not in controller.templates]
  if missing:
    raise ValueError(
      f"the env's motions {missing} have no template in this controller (templates: "
      f"{', '.join(controller.templates)})"
    )
  return TensorDictModule(
    _UnifiedActions(controller, env, schedule), in_keys=["observation"], out_keys=["action"]
  )


class ComposerPolicy:
  """`policy(time_step) -> action` of a `UnifiedController` driving one Composer world.

  env: a `composer.Environment` of a task with `motions`, `active`, `phase`, `directive`
  and `switch` (every tmt_dmc task). `request(motion, directive=None, **plan)` asks for a
  switch; `status()` is the controller's view of the world (active motion, phase, pending).
  """

  def __init__(self, controller, env):
    from tmt_dmc.unified import ComposerRunner

    self.controller = controller
    self.env = env
    self.runner = ComposerRunner(env)

  def request(self, motion, directive=None, **plan):
    self.controller.request(self.runner, 0, motion, directive, **plan)

  def status(self):
    return self.controller.status(self.runner, 0)

  def __call__(self, time_step):
    if time_step.first():
      self.controller.clear_requests()
    return np.asarray(self.controller.act(self.runner)[0])
