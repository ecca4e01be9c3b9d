"""Batches of experience from the batched engine without TorchRL's per-step machinery.

`LeanCollector` is a drop-in for TorchRL's single-process `Collector` over
`BatchedQuadrupedEnv`s, for PPO: it yields the same (worlds, time) TensorDicts, the same
keys, with the same numbers seed for seed (`tests/test_collection.py` compares them bit for
bit). What it leaves out is the cost of the general machinery around every step: the env's
`step`/`step_and_maybe_reset` wrappers, the reset's spec checks and `torch.where` merges,
and a TensorDict per step. Observations, rewards and resets are the env's own numpy code.

Given two envs (each half of the worlds), it also pipelines: while one half's physics
steps in a worker thread (`mujoco.rollout` releases the GIL), the main thread runs the
other half's rewards, resets, observations and policy. The schedule is fixed, so a seeded
run replays exactly; it is not the same stream as one env of all the worlds (each half has
its own random generator), but it is the same as the two halves collected one after the
other without the thread (tested).
"""

import concurrent.futures
import time

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

# Root keys that every step's record carries, besides what the policy writes.
_DONE_KEYS = ("done", "terminated", "truncated")


class _WorldsState:
  """One env's part of the loop: its current root observation and trajectory ids."""

  def __init__(self, env, first_traj_id):
    self.env = env
    self.root = _root(env)
    n = env.num_worlds
    self.traj_ids = torch.arange(first_traj_id, first_traj_id + n)
    self.pending = None  # the physics step in flight: a Future of (sensors, diverged)


def _root(env):
  """The root TensorDict the policy reads: observation, phase and all-false done flags."""
  n = env.num_worlds
  false = torch.zeros(n, 1, dtype=torch.bool)
  return TensorDict(
    {
      "observation": torch.from_numpy(env._observation()),
      "phase": torch.from_numpy(env.phase.astype(np.float32)).reshape(n, 1),
      "done": false,
      "terminated": false.clone(),
      "truncated": false.clone(),
    },
    batch_size=[n],
  )


class LeanCollector:
  """Yields `frames_per_batch`-frame batches of `envs` (one `BatchedQuadrupedEnv`, or a
  list of them, pipelined when there are two) acting with `policy`, until `total_frames`
  (-1: forever) are collected (`pipeline=False`: two envs stepped one after the other,
  the same batches without the thread). The TorchRL `Collector` interface PPO uses: iteration,
  `update_policy_weights_` (a no-op: the policy is used in place) and `shutdown`.

  Like TorchRL's `Collector`, the first batch starts from a full reset, the policy acts in
  exploration mode without gradients, and a world whose episode ends is reset at once
  (its next-step entries keep the terminal observation).
  """

  def __init__(self, envs, policy, frames_per_batch, total_frames=-1, *, pipeline=True):
    self.envs = [envs] if not isinstance(envs, (list, tuple)) else list(envs)
    if not 1 <= len(self.envs) <= 2:
      raise ValueError(f"LeanCollector takes one env or two halves, got {len(self.envs)}")
    self.num_worlds = sum(env.num_worlds for env in self.envs)
    if frames_per_batch % self.num_worlds:
      raise ValueError(
        f"frames_per_batch={frames_per_batch} must be a multiple of the {self.num_worlds} worlds"
      )
    self.policy = policy
    self.steps_per_batch = frames_per_batch // self.num_worlds
    self.total_frames = int(total_frames)
    self.frames = 0
    # Wall seconds inside `physics.step` and, pipelined, waiting for it: what the
    # throughput benchmark splits a batch's time into.
    self.physics_seconds = 0.0
    self.wait_seconds = 0.0
    self._worlds = None
    self._next_traj_id = 0
    self._pool = None
    if len(self.envs) == 2 and pipeline:
      self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="physics")

  def _start(self):
    self._worlds = []
    for env in self.envs:
      env.reset_worlds(np.arange(env.num_worlds))
      self._worlds.append(_WorldsState(env, self._next_traj_id))
      self._next_traj_id += env.num_worlds

  def __iter__(self):
    if self._worlds is None:
      self._start()
    while self.total_frames < 0 or self.frames < self.total_frames:
      batch = self._collect_batch()
      self.frames += batch.numel()
      yield batch

  def _collect_batch(self):
    records = {id(part): [] for part in self._worlds}
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
      for _ in range(self.steps_per_batch):
        for part in self._worlds:
          if part.pending is not None:
            records[id(part)].append(self._finish(part))
          self._act(part)
      for part in self._worlds:
        records[id(part)].append(self._finish(part))
    halves = [torch.stack(records[id(part)], dim=1) for part in self._worlds]
    return halves[0] if len(halves) == 1 else torch.cat(halves, dim=0)

  def _act(self, part):
    """The policy on `part`'s root, and its physics step started (in the pool, if any)."""
    part.step = self.policy(part.root)
    ctrl, pushes = part.env.begin_step(part.step.get("action"))
    if self._pool is None:
      part.pending = _Done(_timed_step(part.env.physics, ctrl, pushes))
    else:
      part.pending = self._pool.submit(_timed_step, part.env.physics, ctrl, pushes)

  def _finish(self, part):
    """Ends `part`'s step in flight: its record (root, policy output, "next"), then resets
    the worlds whose episodes ended and sets the next root."""
    env = part.env
    started = time.perf_counter()
    (sensors, diverged), seconds = part.pending.result()
    self.wait_seconds += time.perf_counter() - started
    self.physics_seconds += seconds
    part.pending = None
    reward, terminated, truncated = env.end_step(sensors, diverged)
    n = env.num_worlds
    done = terminated | truncated
    next_td = TensorDict(
      {
        "observation": torch.from_numpy(env._observation()),
        "phase": torch.from_numpy(env.phase.astype(np.float32)).reshape(n, 1),
        "reward": torch.from_numpy(reward.astype(np.float32)).reshape(n, 1),
        "done": torch.from_numpy(done).reshape(n, 1),
        "terminated": torch.from_numpy(terminated).reshape(n, 1),
        "truncated": torch.from_numpy(truncated).reshape(n, 1),
      },
      batch_size=[n],
    )
    record = part.step.set("next", next_td)
    record.set("collector", TensorDict({"traj_ids": part.traj_ids}, batch_size=[n]))
    ended = np.flatnonzero(done)
    if len(ended):
      env.reset_worlds(ended)
      part.traj_ids = part.traj_ids.clone()
      part.traj_ids[ended] = torch.arange(self._next_traj_id, self._next_traj_id + len(ended))
      self._next_traj_id += len(ended)
      part.root = _root(env)
    else:
      part.root = next_td.exclude("reward")
    return record

  def update_policy_weights_(self, *args, **kwargs):
    """Nothing to send: the collector acts with the policy object itself."""

  def shutdown(self):
    if self._pool is not None:
      self._pool.shutdown(wait=True)
      self._pool = None


def _timed_step(physics, ctrl, pushes):
  started = time.perf_counter()
  out = physics.step(ctrl, pushes)
  return out, time.perf_counter() - started


class _Done:
  """An already computed result with a Future's `result()`."""

  def __init__(self, value):
    self._value = value

  def result(self):
    return self._value
