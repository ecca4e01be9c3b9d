"""The unified controller as a TorchRL policy over `SwitchingWorldsEnv`, and as a Composer
`policy(time_step)`; the rollout of docs/using.md runs here and its outcome is checked."""

import os
import re

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tmt_dmc import tasks
from tmt_dmc.sim.switching_env import SwitchingWorldsEnv
from tmt_dmc.unified import make_controller

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VOCABULARY = ("trot", "canter", "jump")


@pytest.fixture(scope="module")
def controller():
  return make_controller(VOCABULARY)


def docs_block(containing):
  with open(os.path.join(ROOT, "docs", "using.md")) as handle:
    text = handle.read()
  blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
  return next(block for block in blocks if containing in block)


def test_the_docs_rollout_switches_sixteen_worlds():
  namespace = {"__name__": "__snippet__"}
  exec(compile(docs_block("env.rollout("), "docs/using.md", "exec"), namespace)
  rollout, switches = namespace["rollout"], namespace["controller"].switches
  assert rollout.shape == (16, 50)
  final = rollout["next", "motion"][:, -1].flatten().tolist()
  assert final == [1] * 8 + [2] * 8  # canter, then jump, as requested
  assert len(switches) == 16
  assert all(step >= 5 for step, world, *_ in switches if world < 8)  # scheduled at call 5
  assert not rollout["next", "done"].any()
  assert float(rollout["next", "reward"].mean()) > 0.5


def test_specs_and_resets_drop_requests(controller):
  env = SwitchingWorldsEnv(VOCABULARY, num_worlds=3, start_motion="canter", seed=1)
  check_env_specs(env)
  policy = controller.policy_module(env)
  start = env.reset()
  assert start["motion"].flatten().tolist() == [1, 1, 1]
  controller.request(env.worlds, [0, 2], "trot")
  assert set(controller.pending) == {0, 2}
  out = policy(start.clone())
  assert out["action"].shape == (3, 12) and out["action"].dtype == torch.float32
  env.reset()
  assert not controller.pending  # planned on states that are gone
  env.close()


def test_the_module_acts_as_the_templates(controller):
  env = SwitchingWorldsEnv(VOCABULARY, num_worlds=2, seed=2)
  policy = controller.policy_module(env)
  start = env.reset()
  expected = controller.templates["trot"].act(env.worlds.observe())
  np.testing.assert_array_equal(policy(start)["action"].numpy(), expected)
  env.close()


def test_a_policy_needs_every_env_motion(controller):
  env = SwitchingWorldsEnv(("trot", "pace"), num_worlds=1)
  with pytest.raises(ValueError, match="pace"):
    controller.policy_module(env)
  with pytest.raises(ValueError, match="unknown motion 'gallop'"):
    make_controller(VOCABULARY).policy_module(
      SwitchingWorldsEnv(VOCABULARY, num_worlds=1), schedule=[(0, [0], "gallop")]
    )
  env.close()


def test_composer_policy_switches_and_forgets_on_a_new_episode(controller):
  env = tasks.load("hole_jump", random_state=0)
  policy = controller.composer_policy(env)
  time_step = env.reset()
  time_step = env.step(policy(time_step))
  policy.request("canter")
  for _ in range(100):
    if policy.status()["active"] == "canter":
      break
    time_step = env.step(policy(time_step))
  assert policy.status()["active"] == "canter"
  policy.request("jump")
  assert policy.status()["pending"] is not None
  action = policy(env.reset())
  assert action.shape == (12,)
  assert policy.status()["pending"] is None


def test_a_collector_runs_the_scheduled_policy():
  from torchrl.collectors import Collector

  controller = make_controller(("trot", "canter"))
  env = SwitchingWorldsEnv(("trot", "canter"), num_worlds=4, seed=0)
  policy = controller.policy_module(env, schedule=[(1, [0, 1], "canter")])
  collector = Collector(env, policy, frames_per_batch=40, total_frames=80)
  batches = [batch for batch in collector]
  collector.shutdown()
  assert [batch.shape for batch in batches] == [(4, 10), (4, 10)]
  assert sorted(switch[1] for switch in controller.switches) == [0, 1]
  assert batches[-1]["next", "motion"][:, -1].flatten().tolist() == [1, 1, 0, 0]
