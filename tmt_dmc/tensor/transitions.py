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

from tmt_dmc.sim.env import directive_range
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
  # alpha as stored: the mean control reward over the first stable cycle (the paper's
  # sum is this times the window, `stable_window_steps`; `quality(alpha="sum")`)
  accuracy: np.ndarray
  raw_effort: np.ndarray  # N m s, before normalization
  speed: np.ndarray = None  # the destination's forward-speed directive, m/s


def act_all(worlds, templates, observation):
  """Each world's action from the template of its active motion (one batch per motion)."""
  actions = np.zeros((worlds.num_worlds, 12))
  for k, _motion, chosen in worlds.groups():
    actions[chosen] = templates[worlds.names[k]].act(observation[chosen])
  return actions


def first_stable_step(
  pose_error,
  contacts,
  reference_contacts,
  cycle_steps,
  pose_threshold=None,
  agreement_threshold=None,
):
  """Index of the first step opening a stable whole cycle, per world (-1 if none).

  pose_error: (T, K); contacts, reference_contacts: (T, K, 4); cycle_steps: (K,) ints;
  the thresholds (K,) default to `STABLE_POSE_ERROR` and `STABLE_CONTACT_AGREEMENT`.
  Thresholds may also be given per step, (T, K) (a speed directive that changes after
  the switch): each step's pose error is held to its own step's, and a cycle's contact
  agreement to the strictest within it.
  """
  steps, count = pose_error.shape
  if pose_threshold is None:
    pose_threshold = np.full(count, STABLE_POSE_ERROR)
  if agreement_threshold is None:
    agreement_threshold = np.full(count, STABLE_CONTACT_AGREEMENT)
  pose_threshold = np.broadcast_to(np.asarray(pose_threshold, dtype=np.float64), (steps, count))
  agreement_threshold = np.broadcast_to(
    np.asarray(agreement_threshold, dtype=np.float64), (steps, count)
  )
  good_pose = pose_error < pose_threshold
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
    strictest = np.lib.stride_tricks.sliding_window_view(
      agreement_threshold[:, worlds], length, axis=0
    ).max(axis=-1)  # (T-L+1, k)
    ok = (pose_windows >= length) & (agree_windows >= strictest)
    has = ok.any(axis=0)
    first[worlds[has]] = ok[:, has].argmax(axis=0)
  return first


def _window_reduce(values, length, reduce):
  """`reduce` ("max" or "mean") of every length-`length` window along axis 1 of (N, T)."""
  windows = np.lib.stride_tricks.sliding_window_view(values, length, axis=1)
  return windows.max(axis=-1) if reduce == "max" else windows.mean(axis=-1)


# Bins of a moving destination's speed range in which its "stable" thresholds are measured
# (`steady_state`). One pair for the whole range let the stride-scaled jump, which tracks
# looser at its top speeds, fail arrivals there that are as good as its own cycle.
STEADY_SPEED_BINS = 4
# Worlds that measure each destination's steady state, spread over its speed bins.
STEADY_WORLDS = 64


def steady_state(
  templates,
  vocabulary,
  num_worlds=STEADY_WORLDS,
  seconds=3.0,
  seed=0,
  num_threads=None,
  speed_bins=STEADY_SPEED_BINS,
):
  """How each template tracks its own cycle in steady state, dict by motion name.

  Each template runs its own motion from its reference for `seconds`; over the last two
  seconds it gives:
  - `effort_per_cycle`: mean sum |torque| dt (N m s) per cycle, the tensor's effort
    normalizer (as the original release's);
  - `pose_error`: the RMS joint error that counts as "tracking" for this template: the
    larger of `STABLE_POSE_ERROR` and 1.25 x its typical worst error within a cycle;
  - `contact_agreement`: the smaller of `STABLE_CONTACT_AGREEMENT` and 0.9 x its typical
    agreement with the reference's footfalls.
  A transition has ended when the destination tracks as well as it does in its own cycle:
  a template is never asked to be more exact after a switch than it is unperturbed.

  speed_bins > 1 also measures both thresholds in that many equal bins of a moving
  motion's speed range (its worlds spread evenly over them), as `speed_edges`,
  `pose_error_by_speed` and `contact_agreement_by_speed`: a template whose tracking
  loosens with speed (the stride-scaled jump's does) is then held, at each speed, to
  how well it tracks at that speed (`thresholds_of(..., speed=...)`). With 1, every
  speed shares the one pair (what the tensors before the stride-scaled jump used).
  """
  if int(speed_bins) != speed_bins or speed_bins < 1:
    raise ValueError(f"speed_bins counts bins, at least 1; got {speed_bins}")
  out = {}
  worlds = SwitchingWorlds(vocabulary, num_worlds, num_threads=num_threads, seed=seed)
  try:
    steps = round(seconds / worlds.control_timestep)
    settle = steps - round(2.0 / worlds.control_timestep)
    for k, name in enumerate(worlds.names):
      out[name] = _steady_state_of(worlds, templates, k, steps, settle, speed_bins)
  finally:
    worlds.close()
  return out


def _steady_state_of(worlds, templates, k, steps, settle, speed_bins):
  """`steady_state`'s entry of the k-th motion of `worlds`, run for `steps` steps and
  measured from step `settle` on."""
  num_worlds = worlds.num_worlds
  all_worlds = np.arange(num_worlds)
  motion = worlds.motions[k]
  low, high = directive_range(motion)
  binned = speed_bins > 1 and high[0] > low[0]
  directive, bin_of = None, None
  if binned:
    # Worlds spread evenly over the bins, each at a random speed inside its own.
    bin_of = all_worlds % speed_bins
    directive = worlds.random_directive(np.full(num_worlds, k))
    width = (high[0] - low[0]) / speed_bins
    directive[:, 0] = low[0] + width * (bin_of + worlds.rng.random(num_worlds))
  worlds.reset_to_reference(all_worlds, k, worlds.rng.random(num_worlds), directive)
  total, alive, errors, agreements = _own_cycle(worlds, templates, motion, steps, settle)
  per_cycle = total / (steps - settle) * (worlds.periods[k] / worlds.control_timestep)
  keep = alive if alive.any() else np.ones(num_worlds, dtype=bool)
  window = int(stable_window_steps(worlds.periods[k], worlds.control_timestep))
  worst_windows = _window_reduce(errors, window, "max")
  typical_windows = _window_reduce(agreements, window, "mean")
  pose, agreement = _thresholds(worst_windows[keep], typical_windows[keep])
  entry = {
    "effort_per_cycle": float(per_cycle[keep].mean()),
    "pose_error": pose,
    "contact_agreement": agreement,
  }
  if binned:
    by_bin = []
    for b in range(speed_bins):
      chosen = keep & (bin_of == b)
      # A bin where every world fell keeps the whole range's pair.
      by_bin.append(
        _thresholds(worst_windows[chosen], typical_windows[chosen])
        if chosen.any()
        else (pose, agreement)
      )
    entry["speed_edges"] = np.linspace(low[0], high[0], speed_bins + 1).tolist()
    entry["pose_error_by_speed"] = [b[0] for b in by_bin]
    entry["contact_agreement_by_speed"] = [b[1] for b in by_bin]
  return entry


def _own_cycle(worlds, templates, motion, steps, settle):
  """Runs every world in `motion` under its own template for `steps` steps. Returns,
  over the steps from `settle` on: the effort summed (N,), whether each world stayed
  alive throughout (N,), and per step the pose error and the agreement of the feet's
  contacts with the reference's (N, steps - settle)."""
  total = np.zeros(worlds.num_worlds)
  alive = np.ones(worlds.num_worlds, dtype=bool)
  errors, agreements = [], []
  for step in range(steps):
    result = worlds.step(act_all(worlds, templates, worlds.observe()), measure="transition")
    alive &= ~(result["fell"] | result["diverged"])
    if step >= settle:
      total += result["effort"]
      errors.append(result["pose_error"])
      reference = motion.foot_contacts(worlds.phase, worlds.directive[:, 0])
      agreements.append((result["contacts"] == reference).mean(axis=-1))
  return total, alive, np.stack(errors, axis=1), np.stack(agreements, axis=1)


def _thresholds(worst_windows, typical_windows):
  """(pose error, contact agreement) thresholds from worlds' per-window worst error and
  mean agreement: 1.25 x the typical worst, 0.9 x the typical agreement, and no stricter
  than the fixed defaults."""
  return (
    max(STABLE_POSE_ERROR, 1.25 * float(np.median(worst_windows))),
    min(STABLE_CONTACT_AGREEMENT, 0.9 * float(np.median(typical_windows))),
  )


def thresholds_of(steady, names, destination, speed=None):
  """Per-world (pose error, contact agreement) thresholds for destinations `destination`
  (K,), at the destinations' speed directives `speed` (K,) where `steady` has them by
  speed."""
  pose = np.array([steady[names[n]]["pose_error"] for n in destination], dtype=np.float64)
  agreement = np.array(
    [steady[names[n]]["contact_agreement"] for n in destination], dtype=np.float64
  )
  if speed is None:
    return pose, agreement
  speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), pose.shape)
  for i, n in enumerate(destination):
    entry = steady[names[n]]
    if "speed_edges" in entry:
      edges = np.asarray(entry["speed_edges"])
      b = int(np.clip(np.searchsorted(edges, speed[i], side="right") - 1, 0, len(edges) - 2))
      pose[i] = entry["pose_error_by_speed"][b]
      agreement[i] = entry["contact_agreement_by_speed"][b]
  return pose, agreement


def simulate(
  worlds,
  templates,
  source,
  source_phase,
  destination,
  destination_phase,
  steady,
  warmup_s=1.0,
  horizon_s=5.0,
  noise=0.02,
  destination_directive=None,
):
  """Runs one batch of transition samples, one per world; returns their `Outcomes`.

  source, destination: (K,) motion ids of `worlds`' vocabulary; the phases (K,) in
  [0, 1). K must equal `worlds.num_worlds`. The source starts from its reference (with
  `noise`) at the phase that reaches `source_phase` after `warmup_s` (at least two of
  its cycles), so the switch falls exactly on the grid's phase. destination_directive:
  (K, 2) directives for the destination (default: drawn at random within its range).
  """
  count = worlds.num_worlds
  invalid = _warm_up(worlds, templates, source, source_phase, warmup_s, noise)
  if destination_directive is None:
    destination_directive = worlds.random_directive(destination)
  else:
    destination_directive = np.asarray(destination_directive, dtype=np.float64)
  worlds.switch(np.arange(count), destination, destination_phase, destination_directive)
  horizon = int(round(horizon_s / worlds.control_timestep))
  watched = _watch_destination(worlds, templates, horizon, diverged=invalid.copy())
  return _outcomes(worlds, steady, destination, destination_directive, watched)


def _warm_up(worlds, templates, source, source_phase, warmup_s, noise):
  """Runs the source templates from their references up to the switch, timed so that it
  falls on `source_phase`. Returns which samples are invalid: a source that falls or
  blows up before the switch says nothing about the transition, so such samples are
  marked `diverged` and left out of statistics."""
  dt = worlds.control_timestep
  count = worlds.num_worlds
  periods = worlds.periods
  warmup_steps = int(np.ceil(max(warmup_s, 2.0 * periods[source].max()) / dt))
  start_phase = (source_phase - warmup_steps * dt / periods[source]) % 1.0
  worlds.reset_to_reference(np.arange(count), source, start_phase, noise=noise)
  invalid = np.zeros(count, dtype=bool)
  for _ in range(warmup_steps):
    result = worlds.step(act_all(worlds, templates, worlds.observe()), measure="none")
    invalid |= result["diverged"] | result["fell"]
  return invalid


def _watch_destination(worlds, templates, horizon, diverged):
  """Steps the switched worlds `horizon` times. Returns alive and `diverged` (given: the
  invalid samples) over the horizon and per step (horizon, K): the pose error (inf once
  fallen), the feet's contacts and the reference's, the effort and the control reward."""
  count = worlds.num_worlds
  alive = np.ones(count, dtype=bool)
  pose_error = np.zeros((horizon, count))
  contacts = np.zeros((horizon, count, 4), dtype=bool)
  reference_contacts = np.zeros((horizon, count, 4), dtype=bool)
  effort = np.zeros((horizon, count))
  control_reward = np.zeros((horizon, count))
  for step in range(horizon):
    result = worlds.step(act_all(worlds, templates, worlds.observe()), measure="transition")
    alive &= ~result["fell"]
    diverged |= result["diverged"]
    pose_error[step] = np.where(alive, result["pose_error"], np.inf)
    contacts[step] = result["contacts"]
    for _, motion, chosen in worlds.groups():
      reference_contacts[step, chosen] = motion.foot_contacts(
        worlds.phase[chosen], worlds.directive[chosen, 0]
      )
    effort[step] = result["effort"]
    control_reward[step] = result["control_reward"]
  return {
    "alive": alive,
    "diverged": diverged,
    "pose_error": pose_error,
    "contacts": contacts,
    "reference_contacts": reference_contacts,
    "effort": effort,
    "control_reward": control_reward,
  }


def _outcomes(worlds, steady, destination, destination_directive, watched):
  """The `Outcomes` of a watched horizon: stable from the first whole stable cycle, held
  to each destination's thresholds at its speed directive."""
  dt = worlds.control_timestep
  alive, diverged = watched["alive"], watched["diverged"]
  cycle_steps = stable_window_steps(worlds.periods[destination], dt)
  pose_threshold, agreement_threshold = thresholds_of(
    steady, worlds.names, destination, speed=destination_directive[:, 0]
  )
  first = first_stable_step(
    watched["pose_error"],
    watched["contacts"],
    watched["reference_contacts"],
    cycle_steps,
    pose_threshold,
    agreement_threshold,
  )
  stable = (first >= 0) & alive & ~diverged
  duration = np.where(stable, first * dt, np.nan)
  effort, control_reward = watched["effort"], watched["control_reward"]
  raw_effort = np.array([effort[: max(f, 1), i].sum() for i, f in enumerate(first)])
  normalizer = np.array([steady[worlds.names[n]]["effort_per_cycle"] for n in destination])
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
    speed=destination_directive[:, 0].copy(),
  )
