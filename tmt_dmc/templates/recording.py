"""A reference recorded from a template's own simulated cycles: what the walker can do.

A reference a walker cannot follow (one that asks its joints for more torque than they
have, or its feet for forces no contact can give) leaves its template to find another
motion, and the footfall bars then measure the distance between the two. `record` runs a
trained template unpushed at each speed of its stride family, folds every world's states
onto the template's phase, and averages them, per phase bin, into a cycle in the clip
format: a reference the walker has been seen to move through, within its limits. A
template fine-tuned on it (`templates.train --motion=<clip> --init_from=<checkpoint>`)
is asked for a regular version of its own gait.

The cycle's fields, per phase bin, are the means over the worlds' control steps in the
bin (a circular Gaussian over neighbouring bins smooths them, `smoothing` bins wide): joint
angles and velocities, the torso's height, its orientation, linear and angular velocity in
the heading frame, and the feet's centres in the heading frame. A foot is in stance in a
bin where its touch sensor read contact in most of the steps there, and through gaps of up
to `SHORTEST_GAP` of the cycle between two stances (a foot unloading in the ground). Each cycle's forward
velocity is shifted by a constant so that its mean is the directive's speed (the
template's speed error, reported), as a stride family asks of its cycles. Each cycle keeps
its own footfalls (a gait's stances shorten as it speeds up; the family blends each
stance's touchdown and lift-off with the speed), or with `shared_footfalls` takes the
nominal speed's.
"""

import numpy as np

from tmt_dmc import characters
from tmt_dmc.motions import Motion, StrideScaledMotion
from tmt_dmc.motions.motion import check_speed_range
from tmt_dmc.sim import env as sim_env
from tmt_dmc.sim import observations
from tmt_dmc.templates import fidelity

DEFAULT_BINS = 120
DEFAULT_SMOOTHING = 1.0  # bins: the Gaussian's standard deviation
# Gaps in a recorded stance up to this share of the cycle are closed (`_stance_schedule`):
# 0.05 is the stance-break bar's scale, longer than a control step at any shipped period.
SHORTEST_GAP = 0.05


def _heading_quaternion(quat):
  """(N, 4) yaw-only quaternions of (N, 4) orientations."""
  yaw = observations.yaw_of(quat)
  zero = np.zeros_like(yaw)
  return np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)


def reference_fields(qpos, qvel, foot_centres, index):
  """The clip fields (heading frame, see `tmt_dmc.motions.clip`) of (N,) physics states:
  {field: (N, ...)} from qpos (N, nq), qvel (N, nv) and foot centres (N, F, 3)."""
  root, velocity = qpos[:, index.root_qpos], qvel[:, index.root_qvel]
  quat = root[:, 3:7] / np.linalg.norm(root[:, 3:7], axis=-1, keepdims=True)
  heading = _heading_quaternion(quat)
  angular_world = observations.quat_rotate(quat, velocity[:, 3:6])
  feet = foot_centres.copy()
  feet[..., :2] -= root[:, None, :2]
  rotate = np.repeat(heading[:, None], feet.shape[1], axis=1)
  return {
    "joint_angles": qpos[:, index.joint_qpos],
    "joint_velocities": qvel[:, index.joint_qvel],
    "root_height": root[:, 2],
    "root_orientation": sim_env._quat_multiply(heading * [1.0, -1.0, -1.0, -1.0], quat),
    "root_velocity": observations.quat_rotate_inverse(heading, velocity[:, :3]),
    "root_angular_velocity": observations.quat_rotate_inverse(heading, angular_world),
    "foot_positions": observations.quat_rotate_inverse(rotate, feet),
  }


def phase_bin_means(phase, values, bins, smoothing=DEFAULT_SMOOTHING):
  """(bins, ...) circular means of `values` (N, ...) over phase bins centred on k / bins,
  smoothed by a circular Gaussian `smoothing` bins wide (0: none).

  Raises:
    ValueError: where a bin holds no sample (too few worlds or seconds for the bins).
  """
  which = np.floor(np.asarray(phase) * bins + 0.5).astype(int) % bins
  counts = np.bincount(which, minlength=bins).astype(np.float64)
  if np.any(counts == 0):
    raise ValueError(
      f"{int(np.sum(counts == 0))} of {bins} phase bins hold no sample: record more worlds "
      "or seconds, or use fewer bins"
    )
  flat = np.asarray(values, dtype=np.float64).reshape(len(which), -1)
  sums = np.zeros((bins, flat.shape[1]))
  np.add.at(sums, which, flat)
  if smoothing > 0.0:
    offsets = np.arange(-bins // 2, bins // 2)
    kernel = np.exp(-0.5 * (offsets / smoothing) ** 2)
    spectrum = np.fft.rfft(np.roll(kernel, -bins // 2))
    sums = np.fft.irfft(np.fft.rfft(sums, axis=0) * spectrum[:, None], n=bins, axis=0)
    counts = np.fft.irfft(np.fft.rfft(counts) * spectrum, n=bins)
  return (sums / counts[:, None]).reshape((bins,) + np.shape(values)[1:])


def _rollout(template, speed, worlds, seconds, warmup, seed):
  """Unpushed worlds at forward `speed` from random reference phases: per measured control
  step the phases, clip fields and touch contacts of the worlds still up at the end, and
  the share of worlds that stayed up."""
  from tmt_dmc.sim.switching import SwitchingWorlds

  sim = SwitchingWorlds((template.motion,), worlds, seed=seed, action_scale=template.action_scale)
  try:
    rng = np.random.default_rng(seed)
    directive = np.stack([np.full(worlds, speed), np.zeros(worlds)], -1)
    sim.reset_to_reference(np.arange(worlds), np.zeros(worlds, int), rng.random(worlds), directive)
    poses = fidelity.FootPoses(sim.model, sim.character)
    skip, steps = round(warmup / sim.control_timestep), round(seconds / sim.control_timestep)
    phases, fields, contacts = [], [], []
    alive = np.ones(worlds, dtype=bool)
    for step in range(skip + steps):
      result = sim.step(template.act(sim.observe()), measure="none")
      alive &= ~(result["fell"] | result["diverged"])
      if step >= skip:
        centres, _ = poses(sim.physics.state)
        phases.append(sim.phase.copy())
        fields.append(reference_fields(sim.physics.qpos, sim.physics.qvel, centres, sim.index))
        contacts.append(np.asarray(result["contacts"], dtype=np.float64))
  finally:
    sim.close()
  if not alive.any():
    raise ValueError(f"every world fell at {speed:.3f} m/s: there is no motion to record")
  stacked = {key: np.stack([f[key] for f in fields])[:, alive] for key in fields[0]}
  return np.stack(phases)[:, alive], stacked, np.stack(contacts)[:, alive], alive.mean()


def _stance_schedule(contact_share, shortest_gap):
  """(bins, F) stance flags: a foot is down where most steps in the bin saw contact, and
  through a gap of up to `shortest_gap` bins between two stances (a foot that unloads for
  a step in the ground; a reference asks for whole stances)."""
  down = contact_share > 0.5
  for foot in range(down.shape[1]):
    column = down[:, foot]
    if column.all() or not column.any():
      continue
    start = int(np.flatnonzero(column)[0])  # a stance's bin: runs read from there round
    rolled = np.roll(column, -start)
    for gap_start, gap_end in zip(*fidelity._runs(~rolled), strict=True):
      if gap_end - gap_start <= shortest_gap:
        rolled[gap_start:gap_end] = True
    down[:, foot] = np.roll(rolled, start)
  return down


def _cycle(template, speed, samples, contacts, name):
  """The `Motion` at `speed` of a `_recorded` speed's bin means, with `contacts` (bins, F)
  as its footfalls and its forward velocity shifted to a mean of `speed`."""
  bins = len(contacts)
  samples = dict(samples)
  quat = samples["root_orientation"]
  samples["root_orientation"] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
  samples["phase"] = np.arange(bins) / bins
  samples["foot_contacts"] = contacts
  velocity = samples["root_velocity"].copy()
  if speed > 0.0:
    # The cycle integrates its velocity linearly between samples (`Motion`): a plain mean.
    velocity[:, 0] += speed - velocity[:, 0].mean()
  else:
    velocity[:, :2] -= velocity[:, :2].mean(axis=0)
  samples["root_velocity"] = velocity
  return Motion(name, template.motion.period, samples, character=template.motion.character)


def _recorded(template, speed, worlds, seconds, warmup, seed, bins, smoothing):
  """(bin means of the clip fields, stance share per bin (bins, F), figures) at `speed`."""
  phase, fields, contacts, alive_rate = _rollout(template, speed, worlds, seconds, warmup, seed)
  flat_phase = phase.reshape(-1)
  means = {
    key: phase_bin_means(flat_phase, value.reshape((-1,) + value.shape[2:]), bins, smoothing)
    for key, value in fields.items()
  }
  share = phase_bin_means(flat_phase, contacts.reshape(-1, contacts.shape[-1]), bins, 0.0)
  ran = float(np.mean(fields["root_velocity"][..., 0]))
  figures = {"speed": float(speed), "alive_rate": float(alive_rate), "mean_speed": ran}
  return means, share, figures


def checked_speeds(template, speeds=None, speed_range=None):
  """(speeds, index of the nominal one, speed range) of a recording of `template`, checked
  before anything runs (see `record`)."""
  motion = template.motion
  if speeds is None:
    speeds = getattr(motion, "speeds", (motion.speed,))
  speeds = [float(speed) for speed in speeds]
  if not speeds or not np.all(np.isfinite(speeds)) or min(speeds) < 0.0:
    raise ValueError(f"speeds must be finite forward speeds >= 0 m/s; got {speeds}")
  if len(speeds) > 1 and np.any(np.diff(speeds) <= 0.0):
    raise ValueError(f"a stride family's speeds must increase; got {speeds}")
  nominal = int(np.argmin(np.abs(np.asarray(speeds) - motion.speed)))
  if speed_range is None:
    speed_range = motion.speed_range
  speed_range = check_speed_range(speed_range, speeds[nominal], "speed_range")
  return speeds, nominal, speed_range


def record(
  template,
  speeds=None,
  worlds=32,
  seconds=4.0,
  warmup=1.0,
  seed=0,
  bins=DEFAULT_BINS,
  smoothing=DEFAULT_SMOOTHING,
  name=None,
  speed_range=None,
  shared_footfalls=False,
):
  """A reference recorded from `template` (see the module docstring).

  Args:
    template: a `TemplateController`.
    speeds: forward speeds (m/s) of the cycles; default the strides of its motion (a
      `StrideScaledMotion`'s `speeds`) or its one mean speed. Several make a stride family.
    worlds, seconds, warmup, seed: the unpushed worlds per speed, measured seconds after a
      warm-up, and the seed of their random phases.
    bins: phase samples of the recorded cycle.
    smoothing: the Gaussian's width over phase, bins.
    name: the recorded motion's name (default the template's motion's).
    speed_range: the recorded motion's speed directive range, (low, high) m/s; default
      its template's (a narrower one for speeds the template does not hold).
    shared_footfalls: give every cycle the nominal speed's footfalls, rather than each
      its own (whose stances' touchdowns and lift-offs then blend with the speed).

  Returns:
    (motion, figures): the recorded `Motion` (a `StrideScaledMotion` for several speeds)
    and, per speed, the alive rate and mean speed run.
  """
  motion = template.motion
  speeds, nominal, speed_range = checked_speeds(template, speeds, speed_range)
  if int(worlds) < 1 or not seconds > 0 or not warmup >= 0 or int(bins) < 8:
    raise ValueError(
      f"recording needs worlds >= 1, seconds > 0, warmup >= 0, bins >= 8; got {worlds}, "
      f"{seconds}, {warmup}, {bins}"
    )
  name = name or motion.name
  recorded = [
    _recorded(template, speed, int(worlds), seconds, warmup, seed, int(bins), smoothing)
    for speed in speeds
  ]
  schedules = [_stance_schedule(share, int(SHORTEST_GAP * bins)) for _, share, _ in recorded]
  if shared_footfalls:
    schedules = [schedules[nominal]] * len(schedules)
  cycles = [
    _cycle(template, speed, means, contacts, name)
    for speed, (means, _, _), contacts in zip(speeds, recorded, schedules, strict=True)
  ]
  figures = [entry[2] for entry in recorded]
  if len(cycles) == 1:
    (cycle,) = cycles
    result = Motion(
      name, cycle.period, cycle.samples, character=cycle.character, speed_range=speed_range
    )
    return result, figures
  return StrideScaledMotion(cycles, speeds[nominal], speed_range=speed_range), figures


def footfall_summary(motion, speed=None):
  """{duty: per foot, flight}: of a motion's footfall schedule (for the record's report)."""
  contacts = motion.foot_contacts(motion.samples["phase"], speed)
  feet = characters.get(motion.character).feet
  return {
    "duty": {foot: float(d) for foot, d in zip(feet, contacts.mean(axis=0), strict=True)},
    "flight": float(np.mean(~contacts.any(axis=-1))),
  }
