"""What the planners measure of the templates in simulation, once per process: the turn
rate a template really achieves, and the swing of its forward speed within its cycle."""

import numpy as np

from tmt_dmc.sim import observations

_TURN_RATES = {}


def achieved_turn_rate(controller, motion, speed, turn, seconds=4.0, worlds=4):
  """The yaw rate (rad/s) `motion`'s template really turns at under the directive (speed,
  turn), measured once per process in simulation: templates turn short of the directive
  (the trot makes 0.33 of 0.5 rad/s), and a planner that believed the directive would
  aim at targets inside its real turning circle and circle them."""
  from tmt_dmc.sim.switching import SwitchingWorlds

  template = controller.templates[motion]
  key = (motion, template.content_hash, round(float(speed), 6), round(float(turn), 6))
  if key not in _TURN_RATES:
    sim = SwitchingWorlds((motion,), worlds, seed=0)
    try:
      every = np.arange(worlds)
      sim.reset_to_reference(
        every, np.zeros(worlds, int), every / worlds, np.tile([speed, turn], (worlds, 1))
      )
      start = observations.yaw_of(sim.physics.qpos[:, 3:7])
      steps = round(seconds / sim.control_timestep)
      for _ in range(steps):
        sim.step(template.act(sim.observe()))
      turned = (observations.yaw_of(sim.physics.qpos[:, 3:7]) - start + np.pi) % (2 * np.pi) - np.pi
    finally:
      sim.close()
    _TURN_RATES[key] = float(np.mean(turned) / (steps * sim.control_timestep))
  return _TURN_RATES[key]


_SPEED_PROFILES = {}


def speed_profile_of(controller, motion, speed, cells=24, seconds=4.0, worlds=16):
  """(cells,) the forward speed of `motion`'s template, less its mean, by phase cell (m/s),
  measured once per process in simulation at the directive `speed`.

  A gait's torso speed swings within its cycle, where its reference's does not: the canter
  runs 0.1 m/s fast at a third of its cycle and 0.08 slow at three quarters, alike at 1.35,
  1.8 and 2.25 m/s. A planner that extrapolates the speed of the moment over a second
  misplaces the torso by up to 10 cm; this profile turns it into the mean speed."""
  from tmt_dmc.sim.switching import SwitchingWorlds

  template = controller.templates[motion]
  key = (motion, template.content_hash, round(float(speed), 6), int(cells))
  if key not in _SPEED_PROFILES:
    sim = SwitchingWorlds((motion,), worlds, seed=0)
    try:
      every = np.arange(worlds)
      sim.reset_to_reference(
        every, np.zeros(worlds, int), every / worlds, np.tile([speed, 0.0], (worlds, 1))
      )
      steps = round(seconds / sim.control_timestep)
      settle = steps // 4  # leave out the start, while the template finds its stride
      phases, forward = [], []
      for step in range(steps):
        sim.step(template.act(sim.observe()))
        if step >= settle:
          forward.append(observations.forward_speed(sim.physics.qpos[:, 3:7], sim.physics.qvel))
          phases.append(sim.phase.copy())
    finally:
      sim.close()
    phases, forward = np.concatenate(phases), np.concatenate(forward)
    cell = np.floor(phases * cells).astype(int) % cells
    sums = np.bincount(cell, forward, minlength=cells)
    counts = np.maximum(np.bincount(cell, minlength=cells), 1)
    profile = sums / counts
    _SPEED_PROFILES[key] = profile - profile.mean()
  return _SPEED_PROFILES[key]
