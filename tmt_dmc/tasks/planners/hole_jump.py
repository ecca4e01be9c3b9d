"""The hole-jump task's planner.

`HoleJumpPlanner` runs up in `run_motion`, requests the jump at the moment its predicted
flight centres on the hole (it asks the controller for the planned wait and destination
phase, and reads the jump's lift-off phase and flight length off the reference motion),
and runs on after landing.
"""

import dataclasses

import numpy as np
from absl import logging

from tmt_dmc import motions
from tmt_dmc.tasks.planners.base import Planner
from tmt_dmc.tasks.planners.jump_footprint import (
  JumpFootprint,
  flight_of,
  footprint_of,
  footprint_summary,
)
from tmt_dmc.tasks.planners.measurements import speed_profile_of

# The run template's speed follows a new directive with about this time constant.
SPEED_LAG_S = 0.5


@dataclasses.dataclass(frozen=True)
class JumpPlan:
  """How a hole is jumped: the jump's speed directive (None: the jump's nominal speed)
  and which of its flights after the switch crosses the hole (1: the first; 2 lets one
  leap of run-in bring the jump up to its own speed first)."""

  jump_speed: float = None
  flight: int = 1
  run_speed: float = None  # the run-up's preferred speed (None: the planner's run_speed)

  def __post_init__(self):
    if int(self.flight) != self.flight or self.flight < 1:
      raise ValueError(f"JumpPlan.flight counts the jump's flights from 1; got {self.flight}")


# In order of preference; the planner takes the first that clears a hole with room.
# The second plan's 2.85 m/s, not the top of the jump's range (3.0): the stride-scaled
# jump tracks loosest at its top speed, and one 0.645 m hole on the tuning seeds
# (1000-1059) was cleared 0.97 of the time at 2.85 against 0.88 at 2.7. Gaps per plan:
# `python -m benchmarks.jump_plans`.
DEFAULT_PLANS = (JumpPlan(None, 1), JumpPlan(2.85, 2))


def _interpolate_by_speed(footprints, cell, speed):
  """(takeoff, landing, alive) per wait, interpolated between `footprints` (sorted by
  switch speed) at the predicted switch `speed`; alive is the lower of the two ends."""
  speeds = np.array([f.switch_speed for f in footprints])
  takeoff = np.stack([f.takeoff for f in footprints])[:, cell]
  landing = np.stack([f.landing for f in footprints])[:, cell]
  alive = np.nan_to_num(np.stack([f.alive for f in footprints])[:, cell])
  if len(footprints) == 1:
    return takeoff[0], landing[0], alive[0]
  upper = np.clip(np.searchsorted(speeds, speed), 1, len(speeds) - 1)
  lower = upper - 1
  weight = np.clip((speed - speeds[lower]) / (speeds[upper] - speeds[lower]), 0.0, 1.0)
  columns = np.arange(len(cell))

  def blend(values):
    low, high = values[lower, columns], values[upper, columns]
    return low + weight * (high - low)

  return blend(takeoff), blend(landing), np.minimum(alive[lower, columns], alive[upper, columns])


def _resolve_plan(plan, jump_speed, jump_motion):
  """`plan` with its jump speed filled in: `jump_speed` when given (it overrides every
  plan's), else the plan's own, else the jump's nominal speed; checked against the jump
  template's directive range."""
  from tmt_dmc.sim.env import directive_range

  jump = motions.get(jump_motion)
  jump_low, jump_high = directive_range(jump)
  if not isinstance(plan, JumpPlan):
    raise TypeError(f"plans must be JumpPlan(jump_speed, flight) values; got {plan!r}")
  speed = plan.jump_speed if jump_speed is None else jump_speed
  if speed is not None and not jump_low[0] - 1e-6 <= float(speed) <= jump_high[0] + 1e-6:
    raise ValueError(
      f"jump speed {speed} m/s is outside the {jump_motion} template's directive range "
      f"[{jump_low[0]:.2f}, {jump_high[0]:.2f}] m/s"
    )
  if jump_speed is not None:
    return dataclasses.replace(plan, jump_speed=float(jump_speed))
  if plan.jump_speed is None:
    return dataclasses.replace(plan, jump_speed=round(float(jump.speed), 6))
  return plan


def _by_switch_speed(given):
  """A `JumpFootprint` or several, as a list sorted by switch speed."""
  given = [given] if isinstance(given, JumpFootprint) else list(given)
  return sorted(given, key=lambda f: f.switch_speed)


class HoleJumpPlanner(Planner):
  """Run, jump each hole of a `HoleJump` task, run on to the goal.

  The jump is timed from `JumpFootprint`s (measured once per controller in simulation,
  `measure_jump_footprint`, at the low, nominal and top run speeds): at every control
  step of the run-up it predicts, for each wait the controller could switch after, where
  the torso will be and how fast it will run (from the run's mean speed: the speed of the
  moment less the gait's measured swing within its cycle, `speed_profile_of`), so where
  the feet will leave and meet the ground (interpolated between the footprints by that
  speed); it requests the jump at the wait that leaves the most room on both edges of the
  hole, once that wait is imminent.
  Per hole it takes the first of `plans` whose footprints clear the hole with room.
  """

  def __init__(
    self,
    controller,
    runner,
    run_motion="canter",
    jump_motion="jump",
    run_speed=None,
    jump_speed=None,
    footprint=None,
    min_alive=0.9,
    land_motion="trot",
    settle_cycles=1.0,
    turn_gain=1.5,
    lookahead_m=1.0,
    landing_clearance_m=0.07,
    takeoff_clearance_m=0.03,
    plans=DEFAULT_PLANS,
    min_room_m=0.05,
    footprints=None,
    use_speed_profile=True,
    settle_speed=None,
    start_settle_s=1.0,
  ):
    """footprint: a `JumpFootprint` or a list of them, for a single plan; footprints: a
    {JumpPlan: footprint or list} mapping, for several (both for tests and studies: by
    default the footprints are measured per plan). jump_speed: overrides every plan's.
    use_speed_profile: False predicts with the speed of the moment (the planner before
    the swing was measured; for studies). settle_speed: the jump's speed directive for the
    leap after landing when another hole follows (default: its slowest). start_settle_s:
    seconds the start motion runs before the first switch (from a reset its state is not
    the steady one the tensor's transitions start from)."""
    from tmt_dmc.sim.env import directive_range

    self.controller = controller
    self.turn_gain = float(turn_gain)
    self.lookahead_m = float(lookahead_m)
    self.landing_clearance_m = float(landing_clearance_m)
    self.takeoff_clearance_m = float(takeoff_clearance_m)
    self.min_room_m = float(min_room_m)
    self.use_speed_profile = bool(use_speed_profile)
    self._speed_profile = None
    self.runner = runner
    self.run_motion = run_motion
    self.jump_motion = jump_motion
    run, jump = motions.get(run_motion), motions.get(jump_motion)
    self.run_speed = run.speed if run_speed is None else run_speed
    self.lift_phase, self.land_phase, self.flight_length = flight_of(jump)
    self.jump_period = jump.period
    self.run_period = run.period
    self.min_alive = min_alive
    self.land_motion = land_motion
    self.settle_cycles = float(settle_cycles)
    self.start_settle_s = float(start_settle_s)

    self.settle_speed = _settle_speed(jump, settle_speed)

    self._footprints = {}
    if footprint is not None:
      given = _by_switch_speed(footprint)
      footprints = {JumpPlan(given[0].jump_speed, given[0].flight): given}
    if footprints is not None:
      plans = tuple(footprints)
      self._footprints = {
        _resolve_plan(plan, jump_speed, jump_motion): _by_switch_speed(v)
        for plan, v in footprints.items()
      }
    if not plans:
      raise ValueError("plans must hold at least one JumpPlan")
    self.plans = tuple(_resolve_plan(plan, jump_speed, jump_motion) for plan in plans)
    low, high = directive_range(run)
    self.footprint_run_speeds = (float(low[0]), float(self.run_speed), float(high[0]))
    self._warned = set()
    super().__init__(controller, runner)

  def footprints(self, plan):
    """The plan's footprints, sorted by switch speed (measured on first use)."""
    if plan not in self._footprints:
      speeds = sorted(set(self.footprint_run_speeds))
      number = self.plans.index(plan) + 1 if plan in self.plans else None
      measured = [
        footprint_of(
          self.controller,
          self.run_motion,
          self.jump_motion,
          speed,
          plan.jump_speed,
          self.jump_window,
          plan.flight,
          progress=(
            f"jump footprint {k + 1} of {len(speeds)}"
            + (f", plan {number} of {len(self.plans)}" if number else "")
            + f" ({self.run_motion} {speed:.2f} m/s -> {self.jump_motion} "
            f"{plan.jump_speed:.2f} m/s, flight {plan.flight})"
          ),
        )
        for k, speed in enumerate(speeds)
      ]
      self._footprints[plan] = sorted(measured, key=lambda f: f.switch_speed)
    return self._footprints[plan]

  def widest_hole(self, plan):
    """The widest hole the plan's footprints clear (at the best measured run phase and
    speed, with the clearances and `min_room_m` on both edges), m."""
    widest = -np.inf
    for footprint in self.footprints(plan):
      usable = np.nan_to_num(footprint.alive) >= self.min_alive
      gaps = np.where(usable, np.nan_to_num(footprint.gap, nan=-np.inf), -np.inf)
      widest = max(widest, float(gaps.max()))
    clearances = self.landing_clearance_m + self.takeoff_clearance_m + 2 * self.min_room_m
    return widest - clearances

  def plan_for(self, hole):
    """The first plan that clears `hole` (`widest_hole`); the widest-reaching plan, with
    a warning, when none does (the attempt is still made)."""
    width = hole[1] - hole[0]
    for plan in self.plans:
      if self.widest_hole(plan) >= width:
        return plan
    best = max(self.plans, key=self.widest_hole)
    if best not in self._warned:
      self._warned.add(best)
      logging.warning(
        "no jump plan clears a %.3f m hole: the widest, %s, clears %.3f m",
        width,
        best,
        self.widest_hole(best),
      )
    return best

  def plans_summary(self):
    """The jump plans as JSON: per plan the widest hole it clears and its footprints, one
    per measured run speed (measured here if not yet)."""
    rows = []
    for plan in self.plans:
      widest = self.widest_hole(plan)
      rows.append(
        {
          "jump_speed": plan.jump_speed,
          "flight": plan.flight,
          "widest_clearable_hole_m": round(widest, 3) if np.isfinite(widest) else None,
          "footprints": [footprint_summary(f, self.min_alive) for f in self.footprints(plan)],
        }
      )
    return rows

  def episode_summary(self):
    """The plans the episode chose, one per hole."""
    return {"plans": [dataclasses.asdict(p) for p in self.chosen_plans]}

  def evaluation_summary(self):
    """The widest hole any plan clears, the plan the last episode chose for its first
    hole, and every plan's footprints (`plans_summary`)."""
    plans = self.plans_summary()
    widest = max(
      (p["widest_clearable_hole_m"] for p in plans if p["widest_clearable_hole_m"] is not None),
      default=None,
    )
    chosen = dataclasses.asdict(self.chosen_plans[0]) if self.chosen_plans else None
    return {"widest_clearable_hole_m": widest, "plan": chosen, "jump_plans": plans}

  def reset(self):
    self.state = "start"
    self.hole = 0
    self.log = []
    self.margins = []  # (hole, predicted room at the take-off edge, at the landing edge)
    self.chosen_plans = []
    self._landed_step = None
    self.plan = self.plans[0]

  def _request(self, motion, speed, **kwargs):
    self.controller.request(self.runner, 0, motion, directive=(speed, 0.0), **kwargs)
    self.log.append((self.controller.steps, motion))

  @property
  def jump_window(self):
    """Destination phases from which the jump lifts off within 0.3 of its cycle."""
    return ((self.lift_phase - 0.3) % 1.0, self.lift_phase)

  def room(self, physics, hole, speed=None):
    """Per wait (0 .. the controller's horizon): the predicted room (m) at the take-off
    edge and at the landing edge of `hole` (less `landing_clearance_m`) if the jump
    switched after that wait, under the current plan.

    speed: the run's speed directive from now on (default: the current speed held); the
    torso is predicted to reach it with a first-order lag of `SPEED_LAG_S`.
    """
    task = self.runner.task
    footprints = self.footprints(self.plan)
    start, end = hole
    dt = self.runner.control_timestep
    horizon = int(self.controller.max_wait_s / dt)
    waits = np.arange(horizon + 1)
    forward = float(np.dot(physics.data.qvel[task._index.root_qvel][:2], _heading(task, physics)))
    t = waits * dt
    phases = (task.phase + waits * dt / self.run_period) % 1.0
    # The speed of the moment, less the gait's swing at this phase, is the mean speed the
    # footprints are indexed by; the swing's integral places the torso within the cycle.
    profile, offset = self.speed_profile
    cells_now = np.floor(np.array([task.phase, *phases]) * len(profile)).astype(int) % len(profile)
    mean = forward - profile[cells_now[0]]
    swing = offset[cells_now[1:]] - offset[cells_now[0]]
    x = task.torso_x(physics) + mean * t + swing
    at_switch = np.full(len(waits), mean)
    if speed is not None:
      lag = SPEED_LAG_S
      x += (speed - mean) * (t - lag * (1.0 - np.exp(-t / lag)))
      at_switch += (speed - mean) * (1.0 - np.exp(-t / lag))
    cells = footprints[0].cells
    cell = np.floor(phases * cells + 0.5).astype(int) % cells
    takeoff, landing, alive = _interpolate_by_speed(footprints, cell, at_switch)
    before = start - (x + takeoff) - self.takeoff_clearance_m
    # Clearances, because a calf on an edge is a fall: the hind calves slope back from
    # the feet (falls were seen with the hind feet landing 6.5 to 7.5 cm beyond the far
    # edge), and a forefoot on the near edge slips in on the last stance before the flight.
    after = (x + landing) - end - self.landing_clearance_m
    usable = alive >= self.min_alive
    before = np.where(usable & np.isfinite(before), before, -np.inf)
    after = np.where(usable & np.isfinite(after), after, -np.inf)
    return before, after

  @property
  def speed_profile(self):
    """(profile, offset): the run's speed swing by phase cell (`speed_profile_of`, at the
    nominal run speed) and its integral over the cycle, m (both zero-mean)."""
    if self._speed_profile is None:
      if self.use_speed_profile:
        profile = speed_profile_of(self.controller, self.run_motion, self.run_speed)
      else:
        profile = np.zeros(24)
      # Position offset at the start of each cell, from the swing integrated over time.
      offset = np.concatenate([[0.0], np.cumsum(profile)[:-1]]) * self.run_period / len(profile)
      self._speed_profile = (profile, offset - offset.mean())
    return self._speed_profile

  def _run_up_speed(self, physics, hole):
    """The run's speed directive (within its range) that leaves the most room at the
    best switch; the nominal run speed while no switch within the horizon can clear it."""
    from tmt_dmc.sim.env import directive_range

    low, high = directive_range(motions.get(self.run_motion))
    speeds = np.linspace(low[0], high[0], 9)
    best_room = []
    for speed in speeds:
      before, after = self.room(physics, hole, speed)
      best_room.append(np.max(np.minimum(before, after)))
    best_room = np.array(best_room)
    if not np.isfinite(best_room.max()) or best_room.max() < -0.5:
      return self.preferred_run_speed
    # Among the speeds within 2 cm of the best room, the one nearest the nominal speed.
    near = np.flatnonzero(best_room >= best_room.max() - 0.02)
    preferred = self.preferred_run_speed
    return float(speeds[near[np.argmin(np.abs(speeds[near] - preferred))]])

  @property
  def preferred_run_speed(self):
    """The run-up speed the current plan prefers when timing leaves a choice."""
    return self.run_speed if self.plan.run_speed is None else float(self.plan.run_speed)

  def lane_turn(self, physics):
    """The turning-rate directive (within the active motion's range) that steers back
    onto the corridor's centre line: pure pursuit of the point `lookahead_m` ahead on it.
    Without it a small yaw drift of the run (0.14 rad over a 2.5 s canter) carries a fast
    jump off the corridor's side."""
    from tmt_dmc.sim.env import directive_range

    task = self.runner.task
    y = task.torso_xy(physics)[1]
    error = np.arctan2(-y, self.lookahead_m) - task.heading(physics)
    error = (error + np.pi) % (2.0 * np.pi) - np.pi
    low, high = directive_range(task.motion)
    return float(np.clip(self.turn_gain * error, low[1], high[1]))

  def step(self, physics):
    """Called once per control step, before `controller.act`."""
    task = self.runner.task
    holes = task.arena.holes
    if self.state == "start":
      if float(physics.data.time) < self.start_settle_s:
        self.runner.directive[0, 1] = self.lane_turn(physics)
        return
      self.plan = self.plan_for(holes[0])
      self.chosen_plans.append(self.plan)
      self._request(self.run_motion, self.preferred_run_speed)
      self.state = "run"
      return
    self.runner.directive[0, 1] = self.lane_turn(physics)
    if self.state == "run" and self.hole < len(holes) and not self.controller.pending:
      if task.motion.name != self.run_motion:
        return
      # Stride adjustment: the run's speed decides where the torso is when the run's
      # phase next allows a safe switch; choose the speed that leaves the most room.
      speed = self._run_up_speed(physics, holes[self.hole])
      self.runner.directive[0, 0] = speed
      before, after = self.room(physics, holes[self.hole], speed)
      room = np.minimum(before, after)
      best = int(np.argmax(room))
      # Commit once the best switch is imminent: the prediction is freshest then.
      if np.isfinite(room[best]) and best <= 1:
        self.margins.append((self.hole, float(before[best]), float(after[best])))
        self._request(
          self.jump_motion, self.plan.jump_speed, omega_range=self.jump_window, waits=[best]
        )
        self.state = "jump"
      return
    if self.state == "jump" and not self.controller.pending:
      jumping = task.motion.name == self.jump_motion
      _, end = holes[self.hole]
      # Landed: every foot beyond the hole and at least two of them down; run on at once
      # rather than jump again from the far edge.
      feet_x, contacts = _feet(task, physics)
      landed = jumping and feet_x.min() > end + 0.02 and contacts.sum() >= 2
      if landed and self._landed_step is None:
        self._landed_step = self.controller.steps
        if self.hole + 1 < len(holes):
          self.runner.directive[0, 0] = self.settle_speed
      # Then one more jump on the far side before the switch: the tensor's transitions
      # start from the jump's steady cycle, which the landing after a hole is not.
      settle = round(self.settle_cycles * self.jump_period / self.runner.control_timestep)
      if self._landed_step is not None and self.controller.steps - self._landed_step >= settle:
        self._landed_step = None
        self.hole += 1
        # Run on in the gait the tensor lands most reliably in (J->T beats J->C).
        after = self.land_motion if self.hole >= len(holes) else self.run_motion
        if self.hole < len(holes):
          self.plan = self.plan_for(holes[self.hole])
          self.chosen_plans.append(self.plan)
        speed = self.preferred_run_speed if after == self.run_motion else motions.get(after).speed
        self._request(after, speed)
        self.state = "run"


def _settle_speed(jump, settle_speed):
  """The leap after a landing with a hole still ahead: at the jump's slowest directive by
  default, so that the canter run-up to the next hole starts slow enough to be timed (from
  the plan's 3.0 m/s the canter came in at 2.7 m/s, and the best switch left no room at the
  take-off edge: two 0.645 m holes 0.50, against 0.75 slowed; seeds 1040-1079)."""
  from tmt_dmc.sim.env import directive_range

  low, high = directive_range(jump)
  speed = round(float(low[0] if settle_speed is None else settle_speed), 6)
  if not low[0] - 1e-6 <= speed <= high[0] + 1e-6:
    raise ValueError(
      f"settle_speed {speed} m/s is outside the {jump.name} template's "
      f"directive range [{low[0]:.2f}, {high[0]:.2f}] m/s"
    )
  return speed


def _feet(task, physics):
  """(x of the feet's centres, their ground contact flags) of a Composer task."""
  model = physics.model
  prefix = task.walker.mjcf_model.model
  ids = [model.name2id(f"{prefix}/{geom}", "geom") for geom in task.character.foot_geoms]
  contacts = np.zeros(len(ids), dtype=bool)
  for contact in physics.data.contact[: physics.data.ncon]:
    for k, geom in enumerate(ids):
      if geom in (contact.geom1, contact.geom2):
        contacts[k] = True
  return physics.data.geom_xpos[ids, 0].copy(), contacts


def _heading(task, physics):
  yaw = task.heading(physics)
  return np.array([np.cos(yaw), np.sin(yaw)])
