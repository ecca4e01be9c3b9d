"""Template robustness and tracking under pushes: alive, recovery, tracking, footfalls.

    python -m tmt_dmc.templates.evaluate --motion=trot --episodes=100 --seed=0 \
        --push_dv=0.5 --json_out=out/eval_trot.json

Episodes of `--seconds` (20 s) run batched, one world each, from random start phases
under random control directives in the motion's range. Every `--push_interval` (2 s) a
horizontal push in a random direction changes the torso's velocity by `--push_dv` m/s
over 0.1 s. Figures:

- `alive_rate`: episodes that never fall (a non-foot body on the ground) and never
  diverge (the physics blowing up counts as a failure: the env resets such a world at
  once, which would otherwise hide it); `diverged` counts the episodes that did.
- `recovery_rate`: pushes after which the walker is back in its cycle within two cycles
  (or before the next push, if sooner): alive, and over some whole-cycle stretch inside
  that window (half the window for the long stand and sit cycles) the RMS joint
  tracking error, taken over the stretch, is below `--recovered_pose_error` (rad); None
  when no push was given (`push_dv` 0, or episodes shorter than a push and its window).
  `recovery_rate_every_step` asks it of every step of the stretch (stricter; an unpushed
  jump fails it on its own landings).
- `pose_error`: mean RMS joint tracking error (rad) over alive steps.
- `speed_error`: mean |v - v_target| (m/s) of the forward speed averaged over one cycle
  (a gait's speed is its mean over a cycle: a jump's reference itself brakes to 0.7 and
  flies at 2.0 m/s for its 1.5), over the alive whole-cycle windows after the first
  cycle, for the locomotion motions; `turn_error` the same for the turning rate (rad/s);
  `speed_error_by_directive` splits the speed error, with its bias, over five bins of the
  directive: where in its range a template lags.
- `footfalls`: per foot, the fraction of time in contact (duty), the fraction of time
  with no foot down (flight), and for each leg pair the fraction of time both share a
  contact state, beside the reference motion's own values; `contacts_by_phase` the same
  per twentieth of the cycle, averaged over the episodes.
- `fall_causes`, `fall_phases`: which bodies touched the ground in the falls, and when in
  the cycle they happened.
- `action_saturation`: how often each joint's residual action sits at the end of its range
  (|a| > 0.98), and in which tenth of the cycle: where the template asks for more than the
  residual range gives.
"""

import collections

import numpy as np
import torch

from tmt_dmc import characters, utils
from tmt_dmc.progress import bar as progress_bar
from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig, observations

SATURATED = 0.98  # |action| beyond which the tanh-squashed residual counts as saturated


def foot_pairs(feet):
  """Named pairs of feet (indices) whose contacts a gait keeps together or apart: for
  four feet named front/hind + left/right the diagonal, lateral, front and hind pairs; for
  any feet the mirrored (left, right) ones."""
  index = {name: k for k, name in enumerate(feet)}
  quadruped = ("front_left", "front_right", "hind_left", "hind_right")
  if set(quadruped) <= set(index):
    fl, fr, hl, hr = (index[name] for name in quadruped)
    return {
      "diagonal": ((fl, hr), (fr, hl)),
      "lateral": ((fl, hl), (fr, hr)),
      "front": ((fl, fr),),
      "hind": ((hl, hr),),
    }
  mirrored = tuple(
    (index[name], index[name.replace("left", "right")])
    for name in feet
    if "left" in name and name.replace("left", "right") in index
  )
  return {"left_right": mirrored} if mirrored else {}


def footfall_summary(contacts, feet=characters.QUADRUPED.feet):
  """Duty per foot, flight fraction and pair agreement of (T, N, F) contact flags."""
  contacts = np.asarray(contacts, dtype=bool).reshape(-1, len(feet))
  summary = {
    "duty": contacts.mean(axis=0).round(3).tolist(),
    "flight": float((~contacts.any(axis=1)).mean()),
  }
  for name, pairs in foot_pairs(feet).items():
    summary[f"{name}_agreement"] = float(
      np.mean([(contacts[:, a] == contacts[:, b]).mean() for a, b in pairs])
    )
  return summary


def reference_footfalls(motion):
  phases = np.linspace(0.0, 1.0, 400, endpoint=False)
  return footfall_summary(motion.foot_contacts(phases), characters.get(motion.character).feet)


def contacts_by_phase(motion, contacts, phases, bins=20):
  """Per twentieth of the cycle, the fraction of alive steps each foot is down, beside the
  reference's schedule: a gait diagram averaged over every episode ((bins, F) lists)."""
  feet = characters.get(motion.character).feet
  bin_of = np.minimum((phases * bins).astype(int), bins - 1)
  counts = np.maximum(np.bincount(bin_of, minlength=bins), 1)[:, None]
  template = np.stack(
    [np.bincount(bin_of, contacts[:, f], minlength=bins) for f in range(len(feet))], 1
  )
  centres = (np.arange(bins) + 0.5) / bins
  fine = (centres[:, None] + (np.arange(8) / 8 - 0.5 + 1 / 16) / bins).reshape(-1) % 1.0
  reference = motion.foot_contacts(fine).reshape(bins, 8, len(feet)).mean(1)
  return {
    "feet": list(feet),
    "template": (template / counts).round(3).tolist(),
    "reference": np.asarray(reference, float).round(3).tolist(),
  }


def _cycle_mean_error(offsets, window, signed=False):
  """Mean |moving average over `window` steps| of (steps, episodes) offsets (with `signed`,
  the mean of the moving averages themselves: the bias); windows that reach past a fall
  (NaN) are left out. None when there is none."""
  if len(offsets) < window or offsets.shape[1] == 0:
    return None
  kernel = np.ones(window) / window
  means = np.stack(
    [np.convolve(offsets[:, i], kernel, mode="valid") for i in range(offsets.shape[1])], 1
  )
  means = means[np.isfinite(means)]
  if not means.size:
    return None
  return float(np.mean(means if signed else np.abs(means)))


def speed_error_by_directive(offsets, directives, window, bins=5, alive=None):
  """Rows of (directive range, episodes, speed error, bias = mean v - v_target, and with
  `alive` (episodes,) the alive rate) for equal bins of the (episodes,) forward-speed
  directives: where in its range a template lags or falls."""
  edges = np.linspace(directives.min(), directives.max(), bins + 1)
  rows = []
  for pair, inside in utils.bins_of(directives, edges):
    rows.append(
      {
        "directive": list(pair),
        "episodes": int(inside.sum()),
        "speed_error": _cycle_mean_error(offsets[:, inside], window),
        "bias": _cycle_mean_error(offsets[:, inside], window, signed=True),
      }
    )
    if alive is not None:
      rows[-1]["alive_rate"] = float(alive[inside].mean()) if inside.any() else None
  return rows


def evaluate(
  template,
  episodes=100,
  seed=0,
  seconds=20.0,
  push_dv=0.5,
  push_interval=2.0,
  recovered_pose_error=0.2,
  progress=True,
):
  """Runs the protocol; returns the figures as a dict.

  Raises:
    ValueError: naming the argument, for episodes < 1, seconds shorter than one control
      step, a push_dv that is not a finite number >= 0, a push_interval too short for a
      push and a recovery window (0.15 s), or a recovered_pose_error that is not > 0.
  """
  check_protocol(episodes, seconds, push_dv, push_interval, recovered_pose_error)
  motion = template.motion
  steps = round(seconds / 0.025)
  task = EnvConfig(
    max_episode_steps=steps + 1,
    action_scale=template.action_scale,
    push_dv=push_dv,
    push_interval=push_interval,
  )
  env = BatchedQuadrupedEnv(episodes, motion, task, seed=seed)
  push_steps = max(1, round(push_interval / env.control_timestep))
  push_length = max(1, round(0.1 / env.control_timestep))
  # Recovery must happen within two cycles, and before the next push; the calm stretch
  # that proves it lasts a cycle, or half the window where the cycle is long (stand, sit).
  window = min(2 * round(motion.period / env.control_timestep), push_steps - push_length)
  cycle_steps = max(1, min(round(motion.period / env.control_timestep), window // 2))
  period_steps = max(1, round(motion.period / env.control_timestep))
  try:
    trace = _run(template, env, steps, progress)
  finally:
    env.close()
  # Pushes begin at steps push_steps - 1, 2 * push_steps - 1, ... and last 0.1 s; with no
  # push given (push_dv 0) there is no recovery to count, rather than 1.0 over none.
  starts = range(push_steps - 1, steps, push_steps) if push_dv > 0.0 else ()
  recovery = _recoveries(
    trace["per_step_error"], starts, push_length, window, cycle_steps, recovered_pose_error
  )
  result = {
    "motion": motion.name,
    "episodes": episodes,
    "seconds": seconds,
    "push_dv": push_dv,
    **_summary(template, trace, recovery, period_steps),
  }
  return result


def _run(template, env, steps, progress):
  """Runs the template in every world for `steps` control steps; returns what was seen."""
  motion, episodes = template.motion, env.num_worlds
  character = characters.get(motion.character)
  trace = {
    "directives": None,
    "alive": np.ones(episodes, dtype=bool),
    "pose_errors": [],
    "contacts": [],
    "contact_phases": [],
    # Per step forward-speed and turn-rate errors (NaN once fallen), cycle-averaged later.
    "speed_offsets": np.full((steps, episodes), np.nan),
    "turn_offsets": np.full((steps, episodes), np.nan),
    "per_step_error": np.zeros((steps, episodes)),
    "fall_causes": collections.Counter(),
    "fall_phases": [],
    # Saturated actions (|a| > 0.98 of the residual range), per joint and per tenth of the
    # cycle.
    "saturated": np.zeros(character.num_joints),
    "saturated_by_phase": np.zeros(10),
    "steps_by_phase": np.zeros(10),
    "alive_steps": 0,
    "diverged": 0,
    # Where the foot contacts sit in the observation vector, looked up once.
    "feet": observations.layout(character).slices["foot_contacts"],
  }
  td = env.reset()
  trace["directives"] = env.directive.copy()  # each episode's, for the whole episode
  label, counts = f"evaluate {motion.name}", f"control steps of {env.num_worlds} worlds"
  for step in progress_bar(range(steps), label, counts, disable=not progress):
    action = template.act(td["observation"].numpy())
    _count_saturation(trace, env, action)
    td["action"] = torch.from_numpy(action)
    td = env.step(td)["next"]
    _count_falls(trace, env, td, character)
    _record_tracking(trace, env, td, step, motion, character)
  return trace


def _count_saturation(trace, env, action):
  alive = trace["alive"]
  tenth = np.minimum((env.phase[alive] * 10).astype(int), 9)
  hits = np.abs(action[alive]) > SATURATED
  trace["saturated"] += hits.sum(0)
  np.add.at(trace["saturated_by_phase"], tenth, hits.mean(1))
  np.add.at(trace["steps_by_phase"], tenth, 1)
  trace["alive_steps"] += int(alive.sum())


def _count_falls(trace, env, td, character):
  """Worlds that fell or diverged this step: their causes and phases; they stop counting."""
  alive = trace["alive"]
  # A diverged world was reset by the env (only `truncated` says so): a failure too.
  diverged = env.diverged & alive
  fell = td["terminated"].numpy().reshape(-1) & alive
  for world in np.flatnonzero(fell):
    touched = np.flatnonzero(env.fall_touches[world])
    names = [character.fall_touch_sensors[k].removesuffix("_touch") for k in touched]
    trace["fall_causes"].update(names or ["torso_low"])
    trace["fall_phases"].append(float(env.phase[world]))
  trace["fall_causes"].update(["diverged"] * int(diverged.sum()))
  trace["diverged"] += int(diverged.sum())
  alive &= ~(fell | diverged)


def _record_tracking(trace, env, td, step, motion, character):
  """This step's pose error, foot contacts and speed and turn errors of the alive worlds."""
  alive = trace["alive"]
  joints = env.physics.qpos[:, env.index.joint_qpos]
  reference = motion.joint_angles(env.phase, env.directive[:, 0])
  rms = np.sqrt(np.mean((joints - reference) ** 2, axis=-1))
  rms[~alive] = np.inf
  trace["per_step_error"][step] = rms
  if not np.any(alive):
    return
  trace["pose_errors"].append(rms[alive])
  trace["contacts"].append(td["observation"].numpy()[alive][:, trace["feet"]])
  trace["contact_phases"].append(env.phase[alive].copy())
  if motion.speed > 0:
    root_qpos = env.physics.qpos[alive][:, env.index.root_qpos]
    root_qvel = env.physics.qvel[alive][:, env.index.root_qvel]
    forward = observations.forward_speed(root_qpos[:, 3:7], root_qvel)
    trace["speed_offsets"][step, alive] = forward - env.directive[alive, 0]
    yaw_rate = observations.quat_rotate(root_qpos[:, 3:7], root_qvel[:, 3:6])[:, 2]
    trace["turn_offsets"][step, alive] = yaw_rate - env.directive[alive, 1]


def _recoveries(per_step_error, starts, push_length, window, cycle_steps, threshold):
  """(recovered, recovered at every step, pushes) over the pushes starting at `starts`."""
  steps, episodes = per_step_error.shape
  recovered, recovered_every_step, pushes = 0, 0, 0
  for start in starts:
    begin, end = start + push_length, start + push_length + window
    if end > steps:
      break
    errors = per_step_error[begin:end]  # (window, episodes)
    survived = np.isfinite(per_step_error[end - 1])
    recovered += int((recovered_in_window(errors, cycle_steps, threshold) & survived).sum())
    recovered_every_step += int(
      (recovered_in_window(errors, cycle_steps, threshold, every_step=True) & survived).sum()
    )
    pushes += episodes
  return recovered, recovered_every_step, pushes


def _summary(template, trace, recovery, period_steps):
  """The protocol's figures from a run's trace and its recoveries."""
  motion = template.motion
  character = characters.get(motion.character)
  recovered, recovered_every_step, pushes = recovery
  alive, contacts = trace["alive"], trace["contacts"]
  speed_offsets = trace["speed_offsets"][period_steps:]
  alive_steps = max(trace["alive_steps"], 1)
  return {
    "alive_rate": float(alive.mean()),
    "diverged": trace["diverged"],
    "recovery_rate": recovered / pushes if pushes else None,
    "recovery_rate_every_step": recovered_every_step / pushes if pushes else None,
    "pushes": pushes,
    "pose_error": (
      float(np.mean(np.concatenate(trace["pose_errors"]))) if trace["pose_errors"] else None
    ),
    "speed_error": _cycle_mean_error(speed_offsets, period_steps),
    "turn_error": _cycle_mean_error(trace["turn_offsets"][period_steps:], period_steps),
    "speed_error_by_directive": (
      speed_error_by_directive(speed_offsets, trace["directives"][:, 0], period_steps, alive=alive)
      if motion.speed > 0
      else None
    ),
    # Per body, the falls it touched the ground in (one fall may count several bodies;
    # torso_low: the torso sank below its minimum height without touching), and the
    # phases of the clock the falls happened at, in tenths of the cycle.
    "fall_causes": dict(trace["fall_causes"].most_common()),
    "fall_phases": np.histogram(trace["fall_phases"], bins=10, range=(0.0, 1.0))[0].tolist(),
    # Where the residual range binds: the fraction of alive steps each joint's action is
    # saturated, and of joint actions saturated in each tenth of the cycle.
    "action_saturation": {
      "per_joint": dict(
        zip(
          character.joint_names,
          (trace["saturated"] / alive_steps).round(4).tolist(),
          strict=True,
        )
      ),
      "per_phase": (trace["saturated_by_phase"] / np.maximum(trace["steps_by_phase"], 1))
      .round(4)
      .tolist(),
    },
    "footfalls": footfall_summary(np.concatenate(contacts), character.feet) if contacts else None,
    "reference_footfalls": reference_footfalls(motion),
    "contacts_by_phase": (
      contacts_by_phase(motion, np.concatenate(contacts), np.concatenate(trace["contact_phases"]))
      if contacts
      else None
    ),
    "checkpoint": template.metadata,
  }


# The shortest push interval: the 0.1 s push, then at least a control step of recovery window.
MIN_PUSH_INTERVAL = 0.15


def check_protocol(
  episodes, seconds, push_dv, push_interval, recovered_pose_error, names=None, error=ValueError
):
  """Raises `error` naming the argument (or its flag, `names[argument]`) for settings the
  push protocol cannot run: see `evaluate`."""
  names = names or {}

  def name(argument):
    return names.get(argument, argument)

  utils.check_count(name("episodes"), episodes, error=error)
  utils.check_finite(name("seconds"), seconds, low=0.025, error=error)
  utils.check_finite(name("push_dv"), push_dv, low=0.0, error=error)
  utils.check_finite(name("push_interval"), push_interval, low=MIN_PUSH_INTERVAL, error=error)
  utils.check_finite(
    name("recovered_pose_error"), recovered_pose_error, low=0.0, low_open=True, error=error
  )


def recovered_in_window(errors, cycle_steps, threshold, every_step=False):
  """Per episode, whether some whole-cycle stretch of `errors` ((window, episodes) RMS
  joint errors in rad, inf once fallen) tracks the reference within `threshold`: its RMS
  over the cycle, or with `every_step` each of its steps. The RMS over a cycle is the
  test: a jump's own landing exceeds 0.2 rad for a few steps of every cycle, pushed or
  not, so the every-step test fails it even without a push."""
  # (stretches, episodes, cycle_steps): every whole-cycle stretch of each episode.
  stretches = np.lib.stride_tricks.sliding_window_view(errors, cycle_steps, axis=0)
  if every_step:
    return (stretches < threshold).all(axis=-1).any(axis=0)
  return (np.sqrt(np.mean(stretches**2, axis=-1)) < threshold).any(axis=0)


def flight_edges(contacts, feet_x, begin):
  """(x of the last foot to leave the ground, x of the first to meet it again) around the
  flight that starts at step `begin`, from one world's (T, 4) contacts and foot x; None
  when some foot has no contact before or after it."""
  offs, ons = [], []
  for foot in range(contacts.shape[1]):
    down = contacts[:, foot]
    before, after = np.flatnonzero(down[:begin]), np.flatnonzero(down[begin:]) + begin
    if not len(before) or not len(after):
      return None
    offs.append(feet_x[before[-1], foot])
    ons.append(feet_x[after[0], foot])
  return max(offs), min(ons)


def leap_statistics(template, speeds, worlds=64, seconds=5.0, seed=0):
  """How far a template with a flight phase really leaps, per speed directive.

  Unpushed worlds from random phases of the reference; for every flight (>= 4 control
  steps with no foot down) after the first second: the gap along the heading between the
  last foot to leave the ground and the first to meet it again (what a hole must be
  narrower than), and the mean forward speed. The jump's reference leaves 1.18 m.
  """
  from tmt_dmc.sim import rewards
  from tmt_dmc.sim.switching import SwitchingWorlds

  motion = template.motion
  rows = []
  for speed in speeds:
    sim = SwitchingWorlds((motion.name,), worlds, seed=seed)
    try:
      every = np.arange(worlds)
      rng = np.random.default_rng(seed)
      directive = np.tile([float(speed), 0.0], (worlds, 1))
      sim.reset_to_reference(every, np.zeros(worlds, int), rng.random(worlds), directive, 0.02)
      start_xy = sim.physics.qpos[:, :2].copy()
      yaw = observations.yaw_of(sim.physics.qpos[:, 3:7])
      heading = np.stack([np.cos(yaw), np.sin(yaw)], -1)
      steps = round(seconds / sim.control_timestep)
      feet_count = sim.character.num_feet
      contacts = np.zeros((steps, worlds, feet_count), dtype=bool)
      feet_x = np.zeros((steps, worlds, feet_count))
      forward = np.zeros((steps, worlds))
      fell = np.zeros(worlds, dtype=bool)
      for step in range(steps):
        result = sim.step(template.act(sim.observe()))
        fell |= result["fell"] | result["diverged"]
        qpos = sim.physics.qpos
        along = np.sum((qpos[:, :2] - start_xy) * heading, axis=-1)
        feet = rewards.foot_positions_in_heading_frame(
          qpos[:, sim.index.root_qpos], qpos[:, sim.index.joint_qpos], sim.character
        )
        contacts[step] = result["contacts"]
        feet_x[step] = along[:, None] + feet[..., 0]
        forward[step] = np.sum(sim.physics.qvel[:, :2] * heading, axis=-1)
    finally:
      sim.close()
    first_second = round(1.0 / sim.control_timestep)
    gaps = []
    for world in np.flatnonzero(~fell):
      airborne = ~contacts[:, world].any(axis=-1)
      runs = np.convolve(airborne, np.ones(4), mode="valid") >= 4
      starts = np.flatnonzero(runs[1:] & ~runs[:-1]) + 1
      for begin in starts[starts > first_second]:
        edges = flight_edges(contacts[:, world], feet_x[:, world], begin)
        if edges is not None:
          gaps.append(edges[1] - edges[0])
    alive = ~fell
    rows.append(
      {
        "speed_directive": float(speed),
        "alive_rate": float(alive.mean()),
        "mean_forward_speed": float(forward[first_second:, alive].mean()) if alive.any() else None,
        "flights": len(gaps),
        "gap_m": float(np.mean(gaps)) if gaps else None,
        "gap_p10_m": float(np.percentile(gaps, 10)) if gaps else None,
        "gap_p90_m": float(np.percentile(gaps, 90)) if gaps else None,
      }
    )
  return rows
