"""High-level planners: they send motion requests and directives to a `UnifiedController`.

`HoleJumpPlanner` runs up in `run_motion`, requests the jump at the moment its predicted
flight centres on the hole (it asks the controller for the planned wait and destination
phase, and reads the jump's lift-off phase and flight length off the reference motion),
and runs on after landing.
"""

import dataclasses

import numpy as np
from absl import logging

from tmt_dmc import motions
from tmt_dmc.sim import observations
from tmt_dmc.templates.evaluation import flight_edges
from tmt_dmc.walkers.quadruped import LEGS as _LEGS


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


@dataclasses.dataclass
class JumpFootprint:
  """Where a switch from the run to the jump puts the feet down, measured in simulation.

  Per source phase cell of the run motion: `takeoff`, the last ground contact of any foot
  before the jump's flight, and `landing`, the first contact after it (m along the
  heading, relative to the torso at the switch; means over trials), `gap` = landing -
  takeoff (its `gap_spread` a standard deviation), and `alive`, the fraction of trials
  that flew and were still up a second after landing. A hole [start, end] is cleared
  when torso_x(switch) + takeoff < start and torso_x(switch) + landing > end. `flight`
  says which of the jump's flights after the switch crosses (1: the first).
  """

  takeoff: np.ndarray
  landing: np.ndarray
  gap_spread: np.ndarray
  alive: np.ndarray
  trials: np.ndarray
  run_speed: float
  jump_speed: float
  flight: int = 1
  switch_speed: float = None  # the torso's mean forward speed at the switch, m/s

  def __post_init__(self):
    if self.switch_speed is None:
      self.switch_speed = float(self.run_speed)

  @property
  def gap(self):
    return self.landing - self.takeoff

  @property
  def cells(self):
    return len(self.takeoff)


def measure_jump_footprint(
  controller,
  run_motion="canter",
  jump_motion="jump",
  run_speed=None,
  jump_speed=None,
  omega_range=None,
  cells=24,
  worlds=256,
  seed=0,
  num_threads=None,
  flight=1,
):
  """Runs `worlds` flat-ground run->jump switches at random run phases; a JumpFootprint.

  Each world runs `run_motion` for 2 s from a random phase, then switches at once (wait
  0, the destination phase the controller's table picks within `omega_range`), and its
  feet are followed through the jump's `flight`-th flight after the switch (1: the first)
  and a second after its landing.
  """
  from tmt_dmc.sim import rewards
  from tmt_dmc.sim.switching import SwitchingWorlds

  names = tuple(controller.templates)
  for name in (run_motion, jump_motion):
    if name not in names:
      raise ValueError(f"the controller has no {name!r} template; it has {', '.join(names)}")
  run, jump = motions.get(run_motion), motions.get(jump_motion)
  if int(flight) < 1:
    raise ValueError(
      f"flight counts the jump's flights from 1 (the first after the switch); got {flight}"
    )
  run_speed = run.speed if run_speed is None else float(run_speed)
  jump_speed = jump.speed if jump_speed is None else float(jump_speed)
  sim = SwitchingWorlds(names, worlds, seed=seed, num_threads=num_threads)
  rng = np.random.default_rng(seed)
  every = np.arange(worlds)
  saved = dict(controller.pending), controller.steps
  controller.pending.clear()
  try:
    run_id = names.index(run_motion)
    sim.reset_to_reference(
      every,
      np.full(worlds, run_id),
      rng.random(worlds),
      np.tile([run_speed, 0.0], (worlds, 1)),
      0.02,
    )
    dt = sim.control_timestep
    for _ in range(round(2.0 / dt)):
      sim.step(controller.act(sim))
    phases = sim.phase.copy()
    ok = ~np.zeros(worlds, dtype=bool)
    start_xy = sim.physics.qpos[:, :2].copy()
    yaw = observations.yaw_of(sim.physics.qpos[:, 3:7])
    heading = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    forward = np.sum(sim.physics.qvel[:, :2] * heading, axis=-1)
    controller.request(
      sim, every, jump_motion, directive=(jump_speed, 0.0), omega_range=omega_range, waits=[0]
    )
    steps = round((int(flight) * jump.period + 1.5) / dt)
    contacts = np.zeros((steps, worlds, 4), dtype=bool)
    feet_x = np.zeros((steps, worlds, 4))
    for step in range(steps):
      result = sim.step(controller.act(sim))
      ok &= ~(result["fell"] | result["diverged"])
      qpos = sim.physics.qpos
      feet = rewards.foot_positions_in_heading_frame(qpos[:, :7], qpos[:, 7:19])
      along = np.sum((qpos[:, :2] - start_xy) * heading, axis=-1)
      contacts[step] = result["contacts"]
      feet_x[step] = along[:, None] + feet[..., 0]
  finally:
    sim.close()
    controller.pending.clear()
    controller.pending.update(saved[0])
    controller.steps = saved[1]
  takeoff = np.full(worlds, np.nan)
  landing = np.full(worlds, np.nan)
  for world in range(worlds):
    airborne = ~contacts[:, world].any(axis=-1)
    # A flight: a run of >= 4 airborne control steps (0.1 s); take the flight-th.
    runs = np.convolve(airborne, np.ones(4), mode="valid") >= 4
    begins = np.flatnonzero(runs & ~np.concatenate([[False], runs[:-1]]))
    if len(begins) < int(flight):
      ok[world] = False
      continue
    begin = int(begins[int(flight) - 1])
    edges = flight_edges(contacts[:, world], feet_x[:, world], begin)
    if edges is None:
      ok[world] = False
    else:
      takeoff[world], landing[world] = edges
  cell = np.floor(phases * cells + 0.5).astype(int) % cells
  out = {key: np.full(cells, np.nan) for key in ("takeoff", "landing", "gap_spread", "alive")}
  trials = np.bincount(cell, minlength=cells)
  for c in range(cells):
    chosen = cell == c
    good = chosen & ok & np.isfinite(takeoff)
    if chosen.any():
      out["alive"][c] = good.sum() / chosen.sum()
    if good.any():
      out["takeoff"][c] = takeoff[good].mean()
      out["landing"][c] = landing[good].mean()
      out["gap_spread"][c] = (landing[good] - takeoff[good]).std()
  return JumpFootprint(
    **out,
    trials=trials,
    run_speed=run_speed,
    jump_speed=jump_speed,
    flight=int(flight),
    switch_speed=float(forward.mean()),
  )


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


class HoleJumpPlanner:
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
  ):
    """footprint: a `JumpFootprint` or a list of them, for a single plan; footprints: a
    {JumpPlan: footprint or list} mapping, for several (both for tests and studies: by
    default the footprints are measured per plan). jump_speed: overrides every plan's.
    use_speed_profile: False predicts with the speed of the moment (the planner before
    the swing was measured; for studies). settle_speed: the jump's speed directive for the
    leap after landing when another hole follows (default: its slowest)."""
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

    jump_low, jump_high = directive_range(jump)
    # The leap after a landing with a hole still ahead: at the jump's slowest directive by
    # default, so that the canter run-up to the next hole starts slow enough to be timed
    # (from the plan's 3.0 m/s the canter came in at 2.7 m/s, and the best switch left no
    # room at the take-off edge: two 0.645 m holes 0.50, against 0.75 slowed; seeds
    # 1040-1079).
    self.settle_speed = round(float(jump_low[0] if settle_speed is None else settle_speed), 6)
    if not jump_low[0] - 1e-6 <= self.settle_speed <= jump_high[0] + 1e-6:
      raise ValueError(
        f"settle_speed {self.settle_speed} m/s is outside the {jump_motion} template's "
        f"directive range [{jump_low[0]:.2f}, {jump_high[0]:.2f}] m/s"
      )

    def resolve(plan):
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

    def as_list(given):
      given = [given] if isinstance(given, JumpFootprint) else list(given)
      return sorted(given, key=lambda f: f.switch_speed)

    self._footprints = {}
    if footprint is not None:
      given = as_list(footprint)
      footprints = {JumpPlan(given[0].jump_speed, given[0].flight): given}
    if footprints is not None:
      plans = tuple(footprints)
      self._footprints = {resolve(plan): as_list(v) for plan, v in footprints.items()}
    if not plans:
      raise ValueError("plans must hold at least one JumpPlan")
    self.plans = tuple(resolve(plan) for plan in plans)
    low, high = directive_range(run)
    self.footprint_run_speeds = (float(low[0]), float(self.run_speed), float(high[0]))
    self._warned = set()
    self.reset()

  def footprints(self, plan):
    """The plan's footprints, sorted by switch speed (measured on first use)."""
    if plan not in self._footprints:
      measured = [
        footprint_of(
          self.controller,
          self.run_motion,
          self.jump_motion,
          speed,
          plan.jump_speed,
          self.jump_window,
          plan.flight,
        )
        for speed in sorted(set(self.footprint_run_speeds))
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


def _feet(task, physics):
  """(x of the four feet's centres, their ground contact flags) of a Composer task."""
  model = physics.model
  ids = [model.name2id(f"walker/{leg}_foot", "geom") for leg in _LEGS]
  contacts = np.zeros(len(ids), dtype=bool)
  for contact in physics.data.contact[: physics.data.ncon]:
    for k, geom in enumerate(ids):
      if geom in (contact.geom1, contact.geom2):
        contacts[k] = True
  return physics.data.geom_xpos[ids, 0].copy(), contacts


def _heading(task, physics):
  yaw = task.heading(physics)
  return np.array([np.cos(yaw), np.sin(yaw)])


_FOOTPRINTS = {}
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


def footprint_of(
  controller, run_motion, jump_motion, run_speed, jump_speed, omega_range, flight=1, worlds=512
):
  """`measure_jump_footprint`, once per set of templates and settings in a process."""
  key = (
    tuple((name, t.content_hash) for name, t in controller.templates.items()),
    run_motion,
    jump_motion,
    float(run_speed),
    float(jump_speed),
    tuple(np.round(omega_range, 6)),
    int(flight),
    int(worlds),
    id(controller.tables),
  )
  if key not in _FOOTPRINTS:
    _FOOTPRINTS[key] = measure_jump_footprint(
      controller,
      run_motion,
      jump_motion,
      run_speed,
      jump_speed,
      omega_range,
      flight=flight,
      worlds=worlds,
    )
  return _FOOTPRINTS[key]


def run_episode(env, controller, planner, render=None):
  """Plays one episode of a planner-driven task; returns its metrics and timeline.

  render: optional (height, width, camera) to also return labelled frames.
  """
  from tmt_dmc import render as render_lib

  time_step = env.reset()
  planner.reset()
  controller.clear_requests()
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
      motion = self.far_motion if distance > self.far_distance and facing else self.near_motion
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
      still = task.motion.name in (self.rest_motion, "sit") and speed < 0.2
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
