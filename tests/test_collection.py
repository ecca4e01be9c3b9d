"""The lean collector gives TorchRL's `Collector` batches bit for bit; pipelined, its halves'."""

import dataclasses

import pytest
import torch

from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig, observations
from tmt_dmc.sim.collection import LeanCollector
from tmt_dmc.templates import networks
from tmt_dmc.templates import ppo as train

# Pushed every 0.1 s, episodes of 13 steps, noisy starts in other motions: in 40 steps of
# 8 worlds an untrained policy falls at different steps in different worlds (tested below),
# so partial resets, truncations and pushes all come into the comparison.
BUSY = EnvConfig(
  push_dv=0.5, push_interval=0.1, max_episode_steps=13, init_other_motions=0.2, init_noise=0.03
)
WORLDS, STEPS, BATCHES = 8, 4, 10


def _actor():
  torch.manual_seed(0)
  actor, _, _ = networks.make_networks(observations.SIZE, action_size=12, hidden=(16, 16))
  return actor


def _env(num_worlds=WORLDS, seed=3):
  return BatchedQuadrupedEnv(num_worlds, "trot", BUSY, seed=seed, num_threads=1)


def _batches(collector):
  try:
    return [batch.clone() for batch in collector]
  finally:
    collector.shutdown()


def _assert_same(first, second):
  assert len(first) == len(second)
  for a, b in zip(first, second, strict=True):
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
      assert torch.equal(a[key], b[key]), key


def test_lean_batches_are_torchrl_collectors_bit_for_bit():
  frames = WORLDS * STEPS
  reference = _batches(train.local_collector(_env(), _actor(), frames, frames * BATCHES))
  lean = _batches(LeanCollector(_env(), _actor(), frames, frames * BATCHES))
  _assert_same(reference, lean)
  falls = sum(int(batch["next", "terminated"].sum()) for batch in lean)
  ends = torch.cat([batch["next", "done"] for batch in lean], dim=1).squeeze(-1)
  assert falls > 0
  # Worlds end their episodes at different steps: the partial resets are exercised.
  assert (ends.any(0) & ~ends.all(0)).any()
  assert lean[0].batch_size == torch.Size([WORLDS, STEPS])


def test_pipelined_halves_are_the_halves_stepped_in_turn():
  frames = WORLDS * STEPS

  def halves():
    return [_env(WORLDS // 2, seed=3), _env(WORLDS // 2, seed=1003)]

  threaded = _batches(LeanCollector(halves(), _actor(), frames, frames * 3))
  in_turn = _batches(LeanCollector(halves(), _actor(), frames, frames * 3, pipeline=False))
  _assert_same(threaded, in_turn)
  assert threaded[0].batch_size == torch.Size([WORLDS, STEPS])
  # Trajectory ids stay unique across the halves.
  first = threaded[0]["collector", "traj_ids"][:, 0]
  assert len(set(first.tolist())) == WORLDS


def test_lean_collector_refuses_what_it_cannot_collect():
  with pytest.raises(ValueError, match="multiple of the 8 worlds"):
    LeanCollector(_env(), _actor(), 12)
  with pytest.raises(ValueError, match="one env or two halves"):
    LeanCollector([_env(2), _env(2), _env(2)], _actor(), 12)


def test_training_collects_the_same_batches_lean_as_with_torchrl(tmp_path, tiny_ppo, tiny_run):
  runs = {}
  for collection in ("lean", "torchrl"):
    run = dataclasses.replace(tiny_run(256), collection=collection)
    runs[collection] = train.train(tiny_ppo, str(tmp_path / collection), run)
  for key, value in runs["lean"]["actor"].items():
    torch.testing.assert_close(value, runs["torchrl"]["actor"][key], rtol=0, atol=0, msg=key)
  with pytest.raises(ValueError, match="collection must be one of"):
    train.train(tiny_ppo, str(tmp_path / "x"), dataclasses.replace(tiny_run(256), collection="x"))
  remote = dataclasses.replace(tiny_run(256), collection="pipelined", backend="multiprocess")
  with pytest.raises(ValueError, match="is for the local backend"):
    train.train(tiny_ppo, str(tmp_path / "y"), remote)
