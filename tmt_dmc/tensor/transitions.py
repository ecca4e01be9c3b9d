"""Simulating transitions: switch from a source template to a destination template.

One sample of the transition tensor: run the source template from a stable state,
switch when its phase reaches phi to the destination template started at phase omega,
and watch the destination until it has stabilized, the character has fallen, or the
horizon has passed. Everything runs batched, one sample a world (`SwitchingWorlds`).

"Stable" (the end of a transition): the first whole destination cycle, starting at or
after the switch, in which every control step tracks the destination's reference with
RMS joint error below `STABLE_POSE_ERROR` rad and the four feet's contact pattern agrees
with the reference's on at least `STABLE_CONTACT_AGREEMENT` of the (step, foot) pairs.
(Stand and sit, whose cycles last 2 s, need `STABLE_WINDOW_MAX_S` of it.) The original
release finds the end from the feet's contact pattern alone; the pose test
keeps a walker that shuffles its feet in rhythm but in the wrong pose from counting.
"""

import dataclasses

import numpy as np

from tmt_dmc.sim.switching import SwitchingWorlds

STABLE_POSE_ERROR = 0.2
STABLE_CONTACT_AGREEMENT = 0.75
# Stand and sit "cycle" every 2 s: a second of steady tracking is enough to call them stable.
STABLE_WINDOW_MAX_S = 1.0


def stable_window_steps(periods, control_timestep):
  """Steps of the stability window: one destination cycle, at most STABLE_WINDOW_MAX_S."""
  window = np.minimum(np.asarray(periods), STABLE_WINDOW_MAX_S)
  return np.maximum(1, np.round(window / control_timestep).astype(np.int64))


@dataclasses.dataclass
class Outcomes:
  """Per-sample transition outcomes (all (K,) arrays)."""

  alive: np.ndarray  # eta: never fell during the horizon
  diverged: np.ndarray  # the physics blew up: an invalid sample
  stable: np.ndarray  # the destination stabilized within the horizon
  duration: np.ndarray  # Delta t, s: switch -> first stable cycle (NaN if never)
  effort: np.ndarray  # e: sum |torque| dt over the transition / destination's per cycle
  accuracy: np.ndarray  # alpha: mean control reward over the first stable cycle
  raw_effort: np.ndarray  # N m s, before normalization


def act_all(worlds, templates, observation):
  """Each world's action from the template of its active motion (one batch per motion)."""
  actions = np.zeros((worlds.num_worlds, 12))
  for k, _motion, chosen in worlds.groups():
    actions[chosen] = templates[worlds.names[k]].act(observation[chosen])
  return actions


def first_stable_step(pose_error, contacts, reference_contacts, cycle_steps):
  """Index of the first step opening a stable whole cycle, per world (-1 if none).

  pose_error: (T, K); contacts, reference_contacts: (T, K, 4); cycle_steps: (K,) ints.
  """
  steps, count = pose_error.shape
  good_pose = pose_error < STABLE_POSE_ERROR
  agreement = (contacts == reference_contacts).mean(axis=-1)  # (T, K)
  first = np.full(count, -1, dtype=np.int64)
  # Cumulative sums give every window's totals at once; loop over the few cycle lengths.
  pose_cum = np.vstack([np.zeros((1, count)), np.cumsum(good_pose, axis=0)])
  agree_cum = np.vstack([np.zeros((1, count)), np.cumsum(agreement, axis=0)])
  for length in np.unique(cycle_steps):
    worlds = np.flatnonzero(cycle_steps == length)
    if length > steps:
      continue
    pose_windows = pose_cum[length:, worlds] - pose_cum[:-length, worlds]  # (T-L+1, k)
    agree_windows = (agree_cum[length:, worlds] - agree_cum[:-length, worlds]) / length
    ok = (pose_windows >= length) & (agree_windows >= STABLE_CONTACT_AGREEMENT)
    has = ok.any(axis=0)
    first[worlds[has]] = ok[:, has].argmax(axis=0)
  return first


def cycle_effort(templates, vocabulary, num_worlds=64, seconds=3.0, seed=0, num_threads=None):
  """Mean effort (sum |torque| dt, N m s) per stable cycle of each template, dict by name.

  The normalizer of the tensor's effort: each template runs its own motion from its
  reference for `seconds`; the last two seconds are averaged.
  """
  out = {}
  worlds = SwitchingWorlds(vocabulary, num_worlds, num_threads=num_threads, seed=seed)
  try:
    steps = round(seconds / worlds.control_timestep)
    settle = steps - round(2.0 / worlds.control_timestep)
    for k, name in enumerate(worlds.names):
      all_worlds = np.arange(num_worlds)
      worlds.reset_to_reference(all_worlds, k, worlds.rng.random(num_worlds))
      total = np.zeros(num_worlds)
      alive = np.ones(num_worlds, dtype=bool)
      for step in range(steps):
        result = worlds.step(act_all(worlds, templates, worlds.observe()))
        alive &= ~(result["fell"] | result["diverged"])
        if step >= settle:
          total += result["effort"]
      per_cycle = total / (steps - settle) * (worlds.periods[k] / worlds.control_timestep)
      # A template that cannot hold its own motion still needs a finite normalizer.
      out[name] = float(per_cycle[alive].mean()) if alive.any() else float(per_cycle.mean())
  finally:
    worlds.close()
  return out


def simulate(
  worlds,
  templates,
  source,
  source_phase,
  destination,
  destination_phase,
  effort_per_cycle,
  warmup_s=1.0,
  horizon_s=5.0,
  noise=0.02,
):
  """Runs one batch of transition samples, one per world; returns their `Outcomes`.

  source, destination: (K,) motion ids of `worlds`' vocabulary; the phases (K,) in
  [0, 1). K must equal `worlds.num_worlds`. The source starts from its reference (with
  `noise`) at the phase that reaches `source_phase` after `warmup_s` (at least two of
  its cycles), so the switch falls exactly on the grid's phase.
  """
  dt = worlds.control_timestep
  count = worlds.num_worlds
  periods = worlds.periods
  warmup_steps = int(np.ceil(max(warmup_s, 2.0 * periods[source].max()) / dt))
  start_phase = (source_phase - warmup_steps * dt / periods[source]) % 1.0
  worlds.reset_to_reference(np.arange(count), source, start_phase, noise=noise)
  # A source that falls or blows up before the switch says nothing about the
  # transition: such samples are marked invalid (`diverged`) and left out of statistics.
  invalid = np.zeros(count, dtype=bool)
  for _ in range(warmup_steps):
    result = worlds.step(act_all(worlds, templates, worlds.observe()))
    invalid |= result["diverged"] | result["fell"]
  alive = np.ones(count, dtype=bool)
  diverged = invalid.copy()
  destination_directive = worlds.random_directive(destination)
  worlds.switch(np.arange(count), destination, destination_phase, destination_directive)

  horizon = int(round(horizon_s / dt))
  pose_error = np.zeros((horizon, count))
  contacts = np.zeros((horizon, count, 4), dtype=bool)
  reference_contacts = np.zeros((horizon, count, 4), dtype=bool)
  effort = np.zeros((horizon, count))
  control_reward = np.zeros((horizon, count))
  for step in range(horizon):
    result = worlds.step(act_all(worlds, templates, worlds.observe()))
    alive &= ~result["fell"]
    diverged |= result["diverged"]
    pose_error[step] = np.where(alive, result["pose_error"], np.inf)
    contacts[step] = result["contacts"]
    for _, motion, chosen in worlds.groups():
      reference_contacts[step, chosen] = motion.foot_contacts(worlds.phase[chosen])
    effort[step] = result["effort"]
    control_reward[step] = result["control_reward"]

  cycle_steps = stable_window_steps(periods[destination], dt)
  first = first_stable_step(pose_error, contacts, reference_contacts, cycle_steps)
  stable = (first >= 0) & alive & ~diverged
  duration = np.where(stable, first * dt, np.nan)
  raw_effort = np.array([effort[: max(f, 1), i].sum() for i, f in enumerate(first)])
  normalizer = np.array([effort_per_cycle[worlds.names[n]] for n in destination])
  accuracy = np.array(
    [
      control_reward[f : f + c, i].mean() if f >= 0 else np.nan
      for i, (f, c) in enumerate(zip(first, cycle_steps, strict=True))
    ]
  )
  return Outcomes(
    alive=alive & ~diverged,
    diverged=diverged,
    stable=stable,
    duration=duration,
    effort=raw_effort / normalizer,
    accuracy=np.where(stable, accuracy, np.nan),
    raw_effort=raw_effort,
  )
