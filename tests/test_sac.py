"""Soft actor-critic templates (`tmt_dmc.templates.sac`): another training procedure and
network behind the template interface."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from tmt_dmc.sim import observations
from tmt_dmc.sim.env import EnvConfig
from tmt_dmc.templates import checkpoint, sac
from tmt_dmc.templates.config import RunConfig
from tmt_dmc.templates.controller import TemplateController

TINY = sac.SACConfig(
  motion="trot",
  num_worlds=8,
  steps_per_batch=8,
  updates_per_batch=4,
  batch_size=64,
  buffer_size=4096,
  warmup_frames=128,
  hidden=(32, 32),
  env=EnvConfig(max_episode_steps=100),
)


def _run(frames, **changes):
  return RunConfig(total_frames=frames, max_hours=1.0, progress=False, threads=1, **changes)


def test_a_sac_template_loads_acts_and_resumes_as_any_template(tmp_path, rehash_checkpoint):
  payload = sac.train(TINY, str(tmp_path), _run(1024, checkpoint_every=2))
  assert payload["config"]["algorithm"] == "sac" and payload["metadata"]["samples"] == 1024
  path = tmp_path / "trot.pt"
  checkpoint.save(str(path), payload)
  template = TemplateController(checkpoint.load(str(path)))
  assert template.name == "trot" and template.action_scale == TINY.env.action_scale
  obs = np.random.default_rng(0).normal(size=(5, observations.SIZE)).astype(np.float32)
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    expected = template.actor(TensorDict({"observation": torch.as_tensor(obs)}, [5]))["action"]
  np.testing.assert_array_equal(template.act(obs), expected.numpy())
  assert template.act(obs, deterministic=False).shape == (5, 12)
  # The value is the smaller of the two critics' at the deterministic action.
  pair = TensorDict(payload["critic"], batch_size=[2]).unflatten_keys(".")
  inputs = TensorDict({"observation": torch.as_tensor(obs), "action": expected}, [5])
  values = []
  for k in range(2):
    with torch.no_grad(), pair[k].to_module(template.critic):
      values.append(template.critic(inputs.clone())["state_action_value"].reshape(-1))
  assert not torch.equal(values[0], values[1])
  np.testing.assert_allclose(template.value(obs), torch.minimum(*values).numpy(), rtol=1e-6)
  assert np.isfinite(template.value(obs[0]))
  # A killed run resumes where its checkpoint stopped, and only with its own settings.
  resumed = sac.train(TINY, str(tmp_path), _run(2048, checkpoint_every=2, resume=True))
  assert resumed["metadata"]["samples"] == 2048 and resumed["iteration"] == 32
  assert resumed["metadata"]["wall_hours"] > payload["metadata"]["wall_hours"]
  with pytest.raises(ValueError, match=r"other settings: \['hidden'\]"):
    sac.train(TINY.replace(hidden=(16, 16)), str(tmp_path), _run(4096, resume=True))
  # ... and only on the reference it was trained on.
  rehash_checkpoint(tmp_path / "checkpoint.pt")
  with pytest.raises(ValueError, match=r"another reference of its motion"):
    sac.train(TINY, str(tmp_path), _run(4096, resume=True))


def test_sac_settings_refuse_nonsense():
  with pytest.raises(ValueError, match="unknown activation 'swish'"):
    TINY.replace(activation="swish")
  with pytest.raises(ValueError, match="buffer_size 32 is below batch_size 64"):
    TINY.replace(buffer_size=32)
  with pytest.raises(ValueError, match=r"target_update must be in \(0, 1\]"):
    TINY.replace(target_update=0.0)


def test_sac_raises_the_reward_it_starts_learning_from(tmp_path, logged_rewards):
  """A small learning smoke test: on the trot, the reward dips as the entropy-seeking
  policy first explores, then climbs: the last eighth of 10k frames beats the second
  (the first after the warm-up) by more than 0.05 (seeds 0, 1 and 2 gain 0.10, 0.16 and
  0.12 with the temperature starting at 0.01; at 0.05 they gain 0.08, 0.04 and 0.07)."""
  config = TINY.replace(
    num_worlds=16,
    updates_per_batch=16,
    batch_size=256,
    buffer_size=100_000,
    warmup_frames=1024,
    hidden=(64, 64),
    learning_rate=1e-3,
    initial_alpha=0.01,
    init_noise=0.03,
  )
  sac.train(config, str(tmp_path), _run(10240, checkpoint_every=1000))
  rewards = logged_rewards(tmp_path)
  eighths = [np.mean(part) for part in np.array_split(rewards, 8)]
  assert len(rewards) == 80
  assert eighths[-1] > eighths[1] + 0.05, eighths
