"""High-level planners: they send motion requests and directives to a `UnifiedController`.

`HoleJumpPlanner` runs up in `run_motion`, requests the jump at the moment its predicted
flight centres on the hole (it asks the controller for the planned wait and destination
phase, and reads the jump's lift-off phase and flight length off the reference motion),
and runs on after landing.
"""

import numpy as np

from tmt_dmc import motions


def flight_of(motion):
  """(lift-off phase, landing phase, root travel in flight, m) of a motion with a flight."""
  phases = np.linspace(0.0, 1.0, 720, endpoint=False)
  airborne = ~motion.foot_contacts(phases).any(axis=-1)
  if not airborne.any():
    raise ValueError(f"{motion.name} has no flight phase")
  # The flight is the run of airborne samples; find its first sample after a stance one.
  starts = np.flatnonzero(airborne & ~np.roll(airborne, 1))
  lift = starts[0]
  land = lift
  while airborne[land % len(phases)]:
    land += 1
  lift_phase, land_phase = phases[lift], phases[land % len(phases)]
  x_lift = motion.root_position(np.array([lift_phase]))[0, 0]
  x_land = motion.root_position(np.array([land_phase]))[0, 0]
  if land_phase < lift_phase:
    x_land += motion.speed * motion.period
  return float(lift_phase), float(land_phase), float(x_land - x_lift)


# Torso to the hole's edge at lift-off: the forefeet stand ~0.19 m ahead of the torso.
TAKEOFF_CLEARANCE = 0.3


class HoleJumpPlanner:
  """Run, jump each hole of a `HoleJump` task, run on to the goal."""

  def __init__(
    self,
    controller,
    runner,
    run_motion="canter",
    jump_motion="jump",
    run_speed=None,
    jump_speed=None,
  ):
    self.controller = controller
    self.runner = runner
    self.run_motion = run_motion
    self.jump_motion = jump_motion
    run, jump = motions.get(run_motion), motions.get(jump_motion)
    self.run_speed = run.speed if run_speed is None else run_speed
    self.jump_speed = jump.speed if jump_speed is None else jump_speed
    self.lift_phase, self.land_phase, self.flight_length = flight_of(jump)
    self.jump_period = jump.period
    self.reset()

  def reset(self):
    self.state = "start"
    self.hole = 0
    self.log = []

  def _request(self, motion, speed, omega_range=None):
    self.controller.request(self.runner, 0, motion, directive=(speed, 0.0), omega_range=omega_range)
    self.log.append((self.controller.steps, motion))

  @property
  def jump_window(self):
    """Destination phases from which the jump lifts off within 0.3 of its cycle."""
    return ((self.lift_phase - 0.3) % 1.0, self.lift_phase)

  def predicted_liftoff_x(self, physics):
    """Torso x at lift-off if the jump were requested now: the current speed held over
    the wait for the switch and the jump's time from omega* to lift-off."""
    task = self.runner.task
    jump_id = self.runner.names.index(self.jump_motion)
    wait, omega, _ = self.controller.plan(self.runner, 0, jump_id, self.jump_window)
    dt = self.runner.control_timestep
    to_lift = ((self.lift_phase - omega) % 1.0) * self.jump_period
    speed = float(physics.data.qvel[task._index.root_qvel][0])
    return task.torso_x(physics) + speed * (wait * dt + to_lift)

  def step(self, physics):
    """Called once per control step, before `controller.act`."""
    task = self.runner.task
    holes = task.arena.holes
    if self.state == "start":
      self._request(self.run_motion, self.run_speed)
      self.state = "run"
      return
    if self.state == "run" and self.hole < len(holes) and not self.controller.pending:
      start, end = holes[self.hole]
      # Centre the flight on the hole, but lift off before the forefeet reach the edge.
      target = min(0.5 * (start + end) - 0.5 * self.flight_length, start - TAKEOFF_CLEARANCE)
      if self.predicted_liftoff_x(physics) >= target:
        self._request(self.jump_motion, self.jump_speed, self.jump_window)
        self.state = "jump"
      return
    if self.state == "jump" and not self.controller.pending:
      jumping = task.motion.name == self.jump_motion
      _, end = holes[self.hole]
      landed = jumping and task.torso_x(physics) > end + 0.2 and task.phase >= self.land_phase
      if landed:
        self.hole += 1
        self._request(self.run_motion, self.run_speed)
        self.state = "run"


def run_episode(env, controller, planner, render=None):
  """Plays one episode of a planner-driven task; returns its metrics and timeline.

  render: optional (height, width, camera) to also return labelled frames.
  """
  from tmt_dmc import render as render_lib

  time_step = env.reset()
  planner.reset()
  controller.pending.clear()
  timeline = {"time": [], "motion": [], "phase": [], "x": []}
  frames = []
  physics, task = env.physics, env.task
  while not time_step.last():
    planner.step(physics)
    time_step = env.step(controller.act(planner.runner)[0])
    timeline["time"].append(float(physics.data.time))
    timeline["motion"].append(task.motion.name)
    timeline["phase"].append(float(task.phase))
    timeline["x"].append(task.torso_x(physics))
    if render is not None:
      height, width, camera = render
      frame = physics.render(height, width, camera_id=camera)
      frames.append(
        render_lib.label(
          frame, f"{task.motion.name}  t={physics.data.time:.2f}s  phase {task.phase:.2f}"
        )
      )
  return {"metrics": task.metrics(physics), "timeline": timeline, "frames": frames}


class GoalReachPlanner:
  """Steer to the target, canter when far, trot when near, then stand (or sit) on it."""

  def __init__(
    self,
    controller,
    runner,
    far_motion="canter",
    near_motion="trot",
    rest_motion="stand",
    far_distance=4.0,
    turn_gain=1.5,
    then_sit=False,
  ):
    self.controller = controller
    self.runner = runner
    self.far_motion, self.near_motion, self.rest_motion = far_motion, near_motion, rest_motion
    self.far_distance = far_distance
    self.turn_gain = turn_gain
    self.then_sit = then_sit
    self.reset()

  def reset(self):
    self.state = "start"
    self.log = []
    self._distances = []
    self._escape_steps = 0

  def _circling(self, distance, error):
    """True when the target sits inside the turning circle: no progress for 3 s."""
    self._distances.append(distance)
    window = round(3.0 / self.runner.control_timestep)
    if len(self._distances) < window or abs(error) < 1.0:
      return False
    return min(self._distances[-window:]) > self._distances[-window] - 0.2

  def _speed_range(self, name):
    from tmt_dmc.sim.env import directive_range

    low, high = directive_range(motions.get(name))
    return low[0], high[0], low[1], high[1]

  def _error(self, physics):
    task = self.runner.task
    offset = task.target - task.torso_xy(physics)
    return (np.arctan2(offset[1], offset[0]) - task.heading(physics) + np.pi) % (2 * np.pi) - np.pi

  def _steer(self, physics, motion):
    task = self.runner.task
    offset = task.target - task.torso_xy(physics)
    error = self._error(physics)
    low, high, turn_low, turn_high = self._speed_range(motion)
    if self._escape_steps > 0:
      # Straight on, away from a target too close to turn onto; then try again.
      self._escape_steps -= 1
      return np.array([low, 0.0])
    # Slow down when facing away, so that the turn radius stays small.
    speed = low if abs(error) > 0.6 else min(high, max(low, 0.5 * np.linalg.norm(offset)))
    turn = float(np.clip(self.turn_gain * error, turn_low, turn_high))
    return np.array([speed, turn])

  def _request(self, motion, directive):
    self.controller.request(self.runner, 0, motion, directive=directive)
    self.log.append((self.controller.steps, motion))

  def step(self, physics):
    task = self.runner.task
    distance = task.distance(physics)
    if self.state == "start":
      motion = self.far_motion if distance > self.far_distance else self.near_motion
      self._request(motion, self._steer(physics, motion))
      self.state = "move"
      return
    if self.state == "move":
      if self.controller.pending:
        return
      active = task.motion.name
      speed = float(np.linalg.norm(physics.data.qvel[task._index.root_qvel][:2]))
      if distance < 0.25 + 0.35 * speed:
        self._request(self.rest_motion, np.zeros(2))
        self.state = "rest"
        return
      if active == self.far_motion and distance < self.far_distance:
        self._request(self.near_motion, self._steer(physics, self.near_motion))
        return
      if self._escape_steps == 0 and self._circling(distance, self._error(physics)):
        self._escape_steps = round(2.5 / self.runner.control_timestep)
        self._distances.clear()
      self.runner.directive[0] = self._steer(physics, active)
      return
    if self.state == "rest" and self.then_sit and not self.controller.pending:
      if task.motion.name == self.rest_motion:
        self._request("sit", np.zeros(2))
        self.state = "sit"
