"""The goal-reach task's planner: steer to the target, then rest on it."""

import numpy as np

from tmt_dmc import motions
from tmt_dmc.tasks.planners.base import Planner
from tmt_dmc.tasks.planners.measurements import achieved_turn_rate


class GoalReachPlanner(Planner):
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
    start_settle_s=1.0,
  ):
    self.far_motion, self.near_motion, self.rest_motion = far_motion, near_motion, rest_motion
    # An episode starts on the start motion's reference state, not in its template's own
    # cycle, which the tensor's timings were measured from (after `evaluate_pairs`' 1 s
    # warm-up): a trot switched to a turning canter 0.2-0.4 s in fell in 12 of 100 episodes.
    self.start_settle_s = start_settle_s
    self.far_distance = far_distance
    self.turn_gain = turn_gain
    self.then_sit = then_sit
    super().__init__(controller, runner)

  def reset(self):
    super().reset()
    self._progress = []
    self._escape_steps = 0
    self._still_off_target = 0
    self.retries = 0  # approaches after coming to rest off the target

  def _circling(self, distance, error):
    """True when the target sits inside the turning circle: for 3 s, neither nearer
    (by 0.2 m) nor turned towards it (by 0.3 rad). A turn onto a target behind takes
    the trot 6-9 s, while its distance grows at first: judged by distance alone, it was
    cut short by the escape, again and again (seeds 54 and 69 ran away trotting)."""
    self._progress.append((distance, abs(error)))
    window = round(3.0 / self.runner.control_timestep)
    if len(self._progress) < window or abs(error) < 1.0:
      return False
    start_distance, start_error = self._progress[-window]
    recent = self._progress[-window:]
    nearer = min(d for d, _ in recent) <= start_distance - 0.2
    turned = min(e for _, e in recent) <= start_error - 0.3
    return not (nearer or turned)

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
    tight = motion == self.near_motion
    if tight and self._inside_turning_circle(
      physics, offset, low, achieved_turn_rate(self.controller, motion, low, turn_high)
    ):
      # Turning towards it now would circle it forever: straight on until it is outside.
      return np.array([low, 0.0])
    return np.array([speed, turn])

  def _inside_turning_circle(self, physics, offset, speed, turn_rate):
    """True when the target lies inside the tightest circle the walker can turn on
    (radius speed / turn_rate) on the target's side."""
    yaw = self.runner.task.heading(physics)
    ahead = np.cos(yaw) * offset[0] + np.sin(yaw) * offset[1]
    left = -np.sin(yaw) * offset[0] + np.cos(yaw) * offset[1]
    radius = 1.1 * speed / max(turn_rate, 1e-6)
    return bool(np.hypot(ahead, abs(left) - radius) < radius)

  def _request(self, motion, directive):
    self.controller.request(self.runner, 0, motion, directive=directive)
    self.log.append((self.controller.steps, motion))

  def step(self, physics):
    task = self.runner.task
    distance = task.distance(physics)
    if self.state == "start":
      facing = abs(self._error(physics)) <= 1.0
      far = distance > self.far_distance and facing
      if far and float(physics.data.time) < self.start_settle_s:
        self.runner.directive[0] = self._steer(physics, task.motion.name)
        return
      motion = self.far_motion if far else self.near_motion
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
      # Far and facing it: the fast gait; near, or turning round: the tight-turning one.
      if active == self.far_motion and (
        distance < self.far_distance or abs(self._error(physics)) > 1.0
      ):
        self._request(self.near_motion, self._steer(physics, self.near_motion))
        return
      if self._escape_steps == 0 and self._circling(distance, self._error(physics)):
        self._escape_steps = round(2.5 / self.runner.control_timestep)
        self._progress.clear()
      self.runner.directive[0] = self._steer(physics, active)
      return
    if self.state in ("rest", "sit") and not self.controller.pending:
      # Came to rest off the target (a stand requested at speed stops where it stops):
      # once still for half a second outside the radius, walk back on and try again.
      speed = float(np.linalg.norm(physics.data.qvel[task._index.root_qvel][:2]))
      still = task.motion.name in task.resting and speed < 0.2
      off = still and distance > task.radius
      self._still_off_target = self._still_off_target + 1 if off else 0
      if self._still_off_target >= round(0.5 / self.runner.control_timestep):
        self._still_off_target = 0
        self._progress.clear()
        self.retries += 1
        self._request(self.near_motion, self._steer(physics, self.near_motion))
        self.state = "move"
        return
    if self.state == "rest" and self.then_sit and not self.controller.pending:
      if task.motion.name == self.rest_motion:
        self._request("sit", np.zeros(2))
        self.state = "sit"
