"""`UnifiedController`: the template controllers and the transition tensor as one.

It takes requests (world, motion, control directive). On a request it looks ahead over
the source phases its clock will actually visit within `max_wait_s` (one per control
step), picks the step and destination phase with the best value of the selection's
table (Q by default; Γ, ψ or an immediate random switch for the paper's ablation; beyond
the paper, the cautious Q̃ of `tensor.quality` or the verified quality of
`tensor.resampling`, and tables per destination-speed bin with `speed_bins`), waits
for that step, and then switches the world to the destination template at omega*. A
newer request replaces a pending one; `cancel` drops it.

`selection="value"` is the paper's Value Function strategy (after DeepMimic), which needs
no tensor: at every step of a pending request it evaluates the destination template's
value V_n(s, omega) of the current state at `VALUE_PHASES` destination phases. The value
regulates when to switch as well as where: once a whole source cycle has been watched
since the request, the switch fires at the best omega at the first step whose best value
is at least `value_ratio` (`VALUE_RATIO`) of its maximum over the last source cycle (and at
least `value_threshold` where given), or when `max_wait_s` has passed, TMT's own longest
wait. `value_ratio=0` switches at once, at the best omega of the request's step.

It drives any runner with the `SwitchingWorlds` interface (`active`, `phase`, `names`,
`periods`, `control_timestep`, `observe`, `switch`, `groups`), batched or one Composer
world (`ComposerRunner`). `make_controller(vocabulary)` builds one over the shipped
templates of a vocabulary and their tensor.
"""

import dataclasses
import typing

import numpy as np

from tmt_dmc import characters, utils
from tmt_dmc import motions as motion_library
from tmt_dmc import templates as template_library
from tmt_dmc.sim import observations
from tmt_dmc.sim.env import directive_range
from tmt_dmc.tensor import queries, storage
from tmt_dmc.tensor.quality import (
  ALPHAS,
  DEFAULT_ALPHA,
  VARIANCE_OVER,
  Preferences,
  speed_bin,
  speed_weights,
)
from tmt_dmc.tensor.quality import SELECTIONS as TABLE_SELECTIONS
from tmt_dmc.tensor.quality import quality as compute_quality

# The quality tables' selections, then the two that need no tensor.
SELECTIONS = TABLE_SELECTIONS + ("random", "value")
# Destination phases the value-function strategy compares at each step.
VALUE_PHASES = 24
# The value-function strategy's timing (`UnifiedOptions.value_ratio`): switch once the best
# V_n(s, omega) reaches this fraction of its maximum over the last source cycle. Chosen on
# seed 0 (`benchmarks/results/tensor/value_ratio_seed0.json`).
VALUE_RATIO = 1.0
# `make_controller`'s vocabulary unless told: the hole jump's.
DEFAULT_VOCABULARY = ("trot", "canter", "jump")


@dataclasses.dataclass
class Pending:
  destination: int
  switch_step: int  # the controller step at which the switch fires
  destination_phase: float
  directive: np.ndarray
  score: float
  values: list = dataclasses.field(default_factory=list)  # selection="value": best V per step


def _speed_tables(tensor, options):
  """Beyond the paper: with speed_bins=B, one set of tables per B-th of each destination's
  speed range, from the samples whose destination speed lay in it; a request is planned
  on the tables of the speed it asks (`experiments.speed_conditioning`); speed_reach=k also
  counts the samples of the k bins either side, and speed_outside=w the samples of the
  other bins at weight w (`speed_weights`: 0 leaves them out). None without speed_bins."""
  speed_bins, selection = options.speed_bins, options.selection
  if speed_bins is None:
    return None
  if tensor is None or selection not in TABLE_SELECTIONS or selection == "verified":
    raise ValueError(
      "speed_bins needs the tensor itself (its samples' speeds) and a table selection "
      f"other than 'verified'; got selection={selection!r}, tensor={type(tensor).__name__}"
    )
  if isinstance(speed_bins, bool) or not isinstance(speed_bins, int) or speed_bins < 1:
    raise ValueError(f"speed_bins must be a positive integer; got {speed_bins!r}")
  return [
    compute_quality(
      tensor,
      options.preferences,
      weights=weights,
      alpha=options.alpha,
      variance_over=options.variance_over,
    )
    for weights in speed_weights(
      tensor, speed_bins, outside=float(options.speed_outside), reach=int(options.speed_reach)
    )
  ]


@dataclasses.dataclass(frozen=True)
class UnifiedOptions:
  """How a `UnifiedController` carries out requests. The defaults are the paper's: argmax Q
  over the waits within 2 s, straight to the destination, at the requested speed."""

  selection: typing.Literal[SELECTIONS] = "quality"
  """How the switch timing is chosen: a quality table (`quality`: argmax Q, the paper's;
  `outcome`: argmax Γ alone; `stability`: argmax ψ alone; beyond the paper `cautious`, and
  `verified` with fresh samples of the best cells), `random` (switch at once, at a random
  destination phase) or `value` (the destination template's V(s, omega) decides, no tensor)."""
  preferences: Preferences | None = dataclasses.field(default=None, metadata={"flag": None})
  """The consolidated outcome's `tensor.quality.Preferences` (None: 1, 1, 1, the paper's)."""
  max_wait_s: float = 2.0
  """Longest wait for the chosen source phase."""
  value_threshold: float | None = None
  """--selection=value: switch only once the best V reaches this (None: no such floor)."""
  value_ratio: float = VALUE_RATIO
  """--selection=value: wait until the best V_n(s, omega) reaches this fraction, in [0, 1],
  of its maximum over the last source cycle, watched from the request on (0: switch at
  once, as before this option; either way within max_wait_s)."""
  alpha: typing.Literal[ALPHAS] = DEFAULT_ALPHA
  """Control accuracy α of Q: the mean of the control rewards over the first stable cycle
  (the default, better on seed 0) or their sum (the paper's)."""
  variance_over: typing.Literal[VARIANCE_OVER] = "valid"
  """ζ of ψ: the variance of Γ over the neighbourhood's valid samples, or its alive ones
  only (the original release's)."""
  alive_threshold: float | None = None
  """Pick only cells whose neighbourhood is alive in more than this fraction of its samples
  (the original release: 0.9), the best cell when none is within reach; None: no threshold."""
  route: bool = False
  """Follow multi-hop routes where they are more reliable."""
  route_max_s: float | None = None
  """--route: only routes whose destination is expected to have settled within this many
  seconds."""
  route_reliability: dict | None = dataclasses.field(default=None, metadata={"flag": None})
  """--route: {(source, destination): success rate} to rate routes by (measured on other
  trials, `tensor.success.load_reliability`) instead of the tensor's alive fractions."""
  speed_ramp: float | None = None
  """Beyond the paper: after a switch, raise the speed directive from the walker's own speed
  at this rate (m/s per s); unset: the requested speed at once, the paper's protocol."""
  nearest_phase: bool = False
  """Beyond the paper: switch at the control step nearest the chosen cell's grid phase (within
  a source cycle), not the first that rounds to it."""
  speed_bins: int | None = None
  """Beyond the paper: plan each request on tables of the samples whose destination speed lay
  in the same B-th of its range as the speed asked (needs a tensor that records speeds)."""
  speed_reach: int = 0
  """--speed_bins: also count the samples of this many bins either side."""
  speed_outside: float = 0.0
  """--speed_bins: the weight, in [0, 1], of the samples of the other bins (0: left out; 1:
  every sample alike, as the paper's Q)."""
  seed: int = 0
  """Seed of the controller's own draws (the random selection's phases)."""


class UnifiedController:
  """Switches each world between templates at the timings the tensor recommends.

  options: a `UnifiedOptions` (default: the paper's). tables: the tensor's quality tables
  when computed already (else from `tensor`, with `verification`, the fresh samples of
  `tensor.resampling` that selection="verified" needs).
  """

  def __init__(self, templates, tensor=None, options=None, *, tables=None, verification=None):
    options = UnifiedOptions() if options is None else options
    if not isinstance(options, UnifiedOptions):
      raise TypeError(f"options must be a UnifiedOptions; got {type(options).__name__}")
    self.options = options
    selection, preferences = options.selection, options.preferences
    if selection not in SELECTIONS:
      raise ValueError(f"selection must be one of {SELECTIONS}; got {selection!r}")
    _check_templates(templates)
    utils.check_finite("max_wait_s", options.max_wait_s, low=0.0)
    utils.check_finite("value_threshold", options.value_threshold, none=True)
    utils.check_finite("value_ratio", options.value_ratio, 0.0, 1.0)
    utils.check_finite("alive_threshold", options.alive_threshold, 0.0, 1.0, none=True)
    utils.check_finite("speed_outside", options.speed_outside, 0.0, 1.0)
    utils.check_count("speed_reach", options.speed_reach, minimum=0)
    if tables is None and selection not in ("random", "value"):
      if tensor is None:
        raise ValueError("a UnifiedController needs a transition tensor (or its quality tables)")
      tables = compute_quality(
        tensor,
        preferences,
        verification=verification,
        alpha=options.alpha,
        variance_over=options.variance_over,
      )
    if selection in TABLE_SELECTIONS:
      tables.table(selection)  # fails now, naming what is missing, not at the first request
      _check_definitions(tables, options)
      uncovered = [name for name in templates if name not in tables.vocabulary]
      if uncovered:
        raise ValueError(
          f"the tensor covers {list(tables.vocabulary)}, not the templates {uncovered}: no "
          "transition to or from them could be planned; give a tensor of every template's "
          f"motion ({storage.rebuild_command(tuple(templates))})"
        )
    self.speed_tables = _speed_tables(tensor, options)
    self.tensor = tensor  # kept for `save`
    self.templates = templates
    self.tables = tables
    self.selection = selection
    self.max_wait_s = float(options.max_wait_s)
    self.value_threshold = options.value_threshold
    self.value_ratio = float(options.value_ratio)
    self.alive_threshold = options.alive_threshold
    # Beyond the paper: with route=True a request whose direct transition is less
    # reliable than a chain through other motions follows that chain (`plan_route`),
    # playing each intermediate motion for a cycle before the next hop.
    self.route = bool(options.route) and selection in TABLE_SELECTIONS
    self.routes = {}  # world -> remaining hops (motion names) after the pending one
    # route_max_s: only routes whose destination is expected to have settled within this
    # many seconds (`queries.route_seconds`); None: any.
    route_max_s = options.route_max_s
    if route_max_s is not None and not route_max_s > 0.0:
      raise ValueError(f"route_max_s is in seconds, > 0 (or None: any); got {route_max_s}")
    self.route_max_s = route_max_s
    # route_reliability: measured success rates per pair to rate routes by (`plan_route`).
    self.route_reliability = options.route_reliability
    self._route_of = {}  # (source, destination) -> hops: the tables do not change
    # Beyond the paper: with speed_ramp (m/s per s) a switch into a moving motion starts
    # its speed directive at the walker's own forward speed (within the destination's
    # range) and raises it to the requested one at that rate, instead of asking a
    # template at once for a stride far longer than the state it was handed.
    speed_ramp = options.speed_ramp
    if speed_ramp is not None and not speed_ramp > 0.0:
      raise ValueError(f"speed_ramp is in m/s per second, > 0 (or None: off); got {speed_ramp}")
    self.speed_ramp = speed_ramp
    # Beyond the paper: with nearest_phase the switch waits, among the control steps whose
    # source phase rounds to the chosen cell within one source cycle of the first, for the
    # one nearest the cell's grid phase, where the tensor sampled it; by default the first.
    # A jump's step is 5% of its cycle, and 0.02 of a cycle off the grid phase can cost a
    # tenth of its switches (`tensor.resampling`).
    self.nearest_phase = bool(options.nearest_phase)
    self.ramps = {}  # world -> the speed directive it is being raised to
    self._arrived = {}  # world -> step of its last switch
    self.rng = np.random.default_rng(options.seed)
    self.pending = {}
    self.steps = 0
    self.switches = []  # (step, world, source, destination, source phase, destination phase)

  def _tables_for(self, destination_name=None, speed=None):
    """The `QualityTables` a request is planned on: the speed bin's, or the one set."""
    if self.speed_tables is None or speed is None:
      return self.tables
    b = speed_bin(speed, motion_library.get(destination_name), len(self.speed_tables))
    return self.speed_tables[0 if b is None else int(b)]

  def _alive_enough(self, rows, tables, src, cells, dst):
    """`rows` without the cells whose neighbourhood alive fraction η(δ) is at most
    `alive_threshold` (the original release's pick), unless that leaves none within reach."""
    if self.alive_threshold is None:
      return rows
    alive = tables.alive_fraction[src, cells, dst, :]
    kept = np.where(alive > self.alive_threshold, rows, -np.inf)
    return kept if np.any(kept > -np.inf) else rows

  def plan(self, runner, world, destination, omega_range=None, waits=None, speed=None):
    """(steps to wait, destination phase, score) for switching `world` to `destination`.

    omega_range: optional (low, high) cyclic window of destination phases to choose from
    (a task's preference, e.g. a jump that must take off soon after the switch).
    waits: optional control-step waits to choose among (a task's preference on *when*,
    e.g. where a jump must take off); each must lie within `max_wait_s`.
    speed: the destination's forward-speed directive, for `speed_bins`.
    """
    source = int(runner.active[world])
    if self.selection == "random":
      return 0, float(self.rng.random()), 0.0
    if self.selection == "value":
      # Decided step by step in `_fire`; the wait is only an upper bound here.
      return int(self.max_wait_s / runner.control_timestep), 0.0, 0.0
    tables = self._tables_for(runner.names[destination], speed)
    table = tables.table(self.selection)
    src = self.tables.index(runner.names[source])
    dst = self.tables.index(runner.names[destination])
    step_phase = runner.control_timestep / runner.periods[source]
    horizon = max(0, int(self.max_wait_s / runner.control_timestep))
    phases = (runner.phase[world] + step_phase * np.arange(horizon + 1)) % 1.0
    cells = np.floor(phases * self.tables.source_cells + 0.5).astype(int) % self.tables.source_cells
    rows = table[src, cells, dst, :]  # (steps, Q)
    if waits is not None:
      waits = np.atleast_1d(np.asarray(waits, dtype=np.int64))
      if waits.size == 0 or waits.min() < 0 or waits.max() > horizon:
        raise ValueError(
          f"waits must be non-empty control steps within 0..{horizon} (max_wait_s="
          f"{self.max_wait_s}); got {waits.tolist()}"
        )
      allowed = np.zeros(len(rows), dtype=bool)
      allowed[waits] = True
      rows = np.where(allowed[:, None], rows, -np.inf)
    if omega_range is not None:
      omegas = np.arange(self.tables.destination_cells) / self.tables.destination_cells
      low, high = omega_range
      inside = ((omegas - low) % 1.0) <= ((high - low) % 1.0)
      rows = np.where(inside[None, :], rows, -np.inf)
    rows = self._alive_enough(rows, tables, src, cells, dst)
    best_cell = rows.argmax(axis=1)
    best = rows[np.arange(len(rows)), best_cell]
    wait = int(np.argmax(best >= best.max()))  # the earliest of the best
    if self.nearest_phase:
      cycle = int(np.ceil(1.0 / step_phase))
      ties = np.flatnonzero(best[: wait + cycle + 1] >= best.max())
      ties = ties[(cells[ties] == cells[wait]) & (best_cell[ties] == best_cell[wait])]
      offset = (phases[ties] * self.tables.source_cells - cells[ties] + 0.5) % 1.0 - 0.5
      wait = int(ties[np.argmin(np.abs(offset))])
    omega = best_cell[wait] / self.tables.destination_cells
    return wait, float(omega), float(best[wait])

  def request(
    self, runner, worlds, motion, directive=None, omega_range=None, waits=None, _hop=False
  ):
    """Asks `worlds` to move to `motion` (a name), optionally under a new directive.

    omega_range, waits: optional windows of destination phases and of waits (see `plan`).
    """
    worlds = np.atleast_1d(np.asarray(worlds, dtype=np.int64))
    if motion not in runner.names:
      raise ValueError(f"unknown motion {motion!r}; this controller has {', '.join(runner.names)}")
    if directive is not None:
      directive = np.asarray(directive, dtype=np.float64)
      if directive.shape != (2,) or not np.all(np.isfinite(directive)):
        raise ValueError(
          f"directive is (forward speed m/s, turning rate rad/s), two finite numbers; got "
          f"{directive.tolist()}"
        )
    if omega_range is not None:
      bounds = np.asarray(omega_range, dtype=np.float64)
      if bounds.shape != (2,) or not np.all(np.isfinite(bounds)):
        raise ValueError(
          f"omega_range is (low, high), a cyclic window of destination phases, two finite "
          f"numbers; got {bounds.tolist()}"
        )
    destination = runner.names.index(motion)
    for world in worlds:
      world = int(world)
      if not _hop:
        self.routes.pop(world, None)
        source_name = runner.names[int(runner.active[world])]
        if self.route and source_name != motion:
          hops = self._route_hops(source_name, motion)
          if len(hops) > 1:
            self.routes[world] = (hops[1:], directive)
            self.request(runner, [world], hops[0], directive, _hop=True)
            continue
      if directive is None:
        new_directive = runner.random_directive(np.array([destination]))[0]
      else:
        new_directive = np.asarray(directive, dtype=np.float64)
      self.ramps.pop(world, None)
      if runner.active[world] == destination:
        runner.directive[world] = new_directive
        self.pending.pop(world, None)
        continue
      wait, omega, score = self.plan(
        runner, world, destination, omega_range, waits, speed=float(new_directive[0])
      )
      self.pending[world] = Pending(destination, self.steps + wait, omega, new_directive, score)

  def _route_hops(self, source, destination):
    """The motions a request from source to destination goes through (`plan_route`), once
    per pair rather than once per world."""
    key = (source, destination)
    if key not in self._route_of:
      route = queries.plan_route(
        self.tables,
        source,
        destination,
        periods={name: template.period for name, template in self.templates.items()},
        max_seconds=self.route_max_s,
        reliability=self.route_reliability,
      )
      self._route_of[key] = [t.destination for t in route]
    return self._route_of[key]

  def clear_requests(self):
    """Forgets every world's pending request and route: for a new batch of episodes in the
    same worlds (a route left over from the last batch would hijack a fresh world)."""
    self.pending.clear()
    self.routes.clear()
    self._arrived.clear()
    self.ramps.clear()

  def cancel(self, worlds):
    """Drops the pending requests of `worlds`."""
    for world in np.atleast_1d(worlds):
      self.pending.pop(int(world), None)

  def forget_worlds(self, worlds):
    """Drops the pending requests, routes and speed ramps of `worlds` (reset worlds)."""
    for world in np.atleast_1d(worlds):
      for held in (self.pending, self.routes, self.ramps, self._arrived):
        held.pop(int(world), None)

  def save(self, path):
    """Writes the templates, the tensor and the options to `path`, one zip of numpy arrays
    and a JSON header, hash-checked (`tmt_dmc.artifact`)."""
    from tmt_dmc import artifact

    artifact.save(self, path)

  @staticmethod
  def load(path):
    """The controller saved at `path` by `save`, its hashes checked (`tmt_dmc.artifact`)."""
    from tmt_dmc import artifact

    return artifact.load(path)

  def policy_module(self, env, schedule=()):
    """This controller as a TorchRL `TensorDictModule` over a `SwitchingWorldsEnv`
    (`tmt_dmc.policies.torchrl_policy`)."""
    from tmt_dmc import policies

    return policies.torchrl_policy(self, env, schedule)

  def composer_policy(self, env):
    """This controller as `policy(time_step) -> action` for one Composer world, e.g.
    `dm_control.viewer.launch(env, policy)` (`tmt_dmc.policies.ComposerPolicy`)."""
    from tmt_dmc import policies

    return policies.ComposerPolicy(self, env)

  def _best_values(self, runner, observation, worlds):
    """(best V_n(s, omega), its omega) of each pending world in `worlds` (its destination's
    value of the current state at `VALUE_PHASES` destination phases), batched per
    destination."""
    omegas = np.arange(VALUE_PHASES) / VALUE_PHASES
    angle = 2.0 * np.pi * omegas
    phase_rows = np.stack([np.sin(angle), np.cos(angle)], -1)
    best, best_omega = np.zeros(len(worlds)), np.zeros(len(worlds))
    destinations = np.array([self.pending[w].destination for w in worlds])
    for destination in np.unique(destinations):
      chosen = np.flatnonzero(destinations == destination)
      template = self.templates[runner.names[destination]]
      slices = observations.layout(template.character).slices
      rows = np.repeat(observation[[worlds[k] for k in chosen]], VALUE_PHASES, axis=0)
      rows[:, slices["phase"]] = np.tile(phase_rows, (len(chosen), 1))
      directives = np.array([self.pending[worlds[k]].directive for k in chosen])
      rows[:, slices["directive"]] = np.repeat(directives, VALUE_PHASES, axis=0)
      values = template.value(rows).reshape(len(chosen), -1)
      best[chosen] = values.max(axis=1)
      best_omega[chosen] = omegas[values.argmax(axis=1)]
    return best, best_omega

  def _value_choices(self, runner, observation):
    """Switches value-strategy requests whose best V_n(s, omega) is good enough now: at
    least `value_threshold`, and at least `value_ratio` of its maximum over the last source
    cycle (a whole cycle watched since the request); at `max_wait_s` in any case."""
    worlds = list(self.pending)
    best, best_omega = self._best_values(runner, observation, worlds)
    for world, value, omega in zip(worlds, best, best_omega, strict=True):
      pending = self.pending[world]
      pending.values.append(float(value))
      ready = self.value_threshold is None or value >= self.value_threshold
      if self.value_ratio > 0.0:
        period = runner.periods[int(runner.active[world])]
        cycle = max(1, int(round(period / runner.control_timestep)))
        peak = max(pending.values[-cycle:])
        # value_ratio of the peak (of a negative peak too: within (1 - ratio) |peak| of it).
        floor = peak - (1.0 - self.value_ratio) * abs(peak)
        ready &= len(pending.values) >= cycle and value >= floor
      if ready or pending.switch_step <= self.steps:
        pending.switch_step = self.steps
        pending.destination_phase = float(omega)
        pending.score = float(value)

  def _fire(self, runner):
    if self.selection == "value" and self.pending:
      self._value_choices(runner, runner.observe())
    due = [w for w, p in self.pending.items() if p.switch_step <= self.steps]
    # The walkers' forward speeds, for ramps: one observation for every world that fires.
    observation = runner.observe() if due and self.speed_ramp is not None else None
    for world in due:
      pending = self.pending.pop(world)
      self.switches.append(
        (
          self.steps,
          world,
          int(runner.active[world]),
          pending.destination,
          float(runner.phase[world]),
          pending.destination_phase,
        )
      )
      runner.switch([world], pending.destination, pending.destination_phase, pending.directive)
      self._arrived[world] = self.steps
      if self.speed_ramp is not None:
        character = self.templates[runner.names[pending.destination]].character
        slices = observations.layout(character).slices
        forward = float(observation[world, slices["torso_velocity"]][0])
        self._start_ramp(runner, world, pending.destination, pending.directive, forward)

  def _start_ramp(self, runner, world, destination, directive, forward):
    low, _ = directive_range(motion_library.get(runner.names[destination]))
    target = float(directive[0])
    if low[0] <= 0.0:
      return  # stand and sit hold still
    start = min(target, max(float(low[0]), forward))
    if start < target:
      runner.directive[world, 0] = start
      self.ramps[world] = target

  def _raise_speeds(self, runner):
    step = self.speed_ramp * runner.control_timestep
    for world, target in list(self.ramps.items()):
      speed = min(target, float(runner.directive[world, 0]) + step)
      runner.directive[world, 0] = speed
      if speed >= target:
        self.ramps.pop(world)

  def _next_hops(self, runner):
    """Requests the next hop of a route once a cycle of the intermediate motion has run."""
    for world, (hops, directive) in list(self.routes.items()):
      if world in self.pending or world not in self._arrived:
        continue
      cycle = int(round(runner.periods[int(runner.active[world])] / runner.control_timestep))
      if self.steps - self._arrived[world] >= cycle:
        next_motion, rest = hops[0], hops[1:]
        if rest:
          self.routes[world] = (rest, directive)
        else:
          self.routes.pop(world)
        self.request(runner, [world], next_motion, directive, _hop=True)

  @property
  def character(self):
    """The `Character` of the templates' motions (one for all, checked on loading)."""
    return characters.get(next(iter(self.templates.values())).motion.character)

  @property
  def num_joints(self):
    return self.character.num_joints

  def act(self, runner):
    """Fires due switches, then each world's action from its active template."""
    if self.routes:
      self._next_hops(runner)
    if self.ramps:
      self._raise_speeds(runner)
    self._fire(runner)
    observation = runner.observe()
    actions = np.zeros((runner.num_worlds, self.num_joints))
    for k, _motion, chosen in runner.groups():
      actions[chosen] = self._template_of(runner.names[k]).act(observation[chosen])
    self.steps += 1
    return actions

  def _template_of(self, name):
    template = self.templates.get(name)
    if template is None:
      raise ValueError(
        f"the runner's motion {name!r} has no template here (templates: "
        f"{', '.join(self.templates) or 'none'}); give the controller one for each runner motion"
      )
    return template

  def status(self, runner, world=0):
    """The active template, its phase and the pending request of `world`."""
    pending = self.pending.get(world)
    return {
      "active": runner.names[int(runner.active[world])],
      "phase": float(runner.phase[world]),
      "pending": None
      if pending is None
      else {
        "destination": runner.names[pending.destination],
        "in_steps": pending.switch_step - self.steps,
        "destination_phase": pending.destination_phase,
      },
    }


def make_controller(vocabulary=DEFAULT_VOCABULARY, tensor_path=None, **options):
  """A `UnifiedController` over the shipped templates of `vocabulary` and their tensor
  (`tensor_path`, or the shipped one), checked against the templates' hashes; `options`
  are `UnifiedOptions` fields (e.g. `route=True, speed_ramp=1.0`)."""
  loaded = {name: template_library.load(name) for name in vocabulary}
  tensor = storage.load_for(loaded, tensor_path)
  return UnifiedController(loaded, tensor, UnifiedOptions(**options))


def _check_definitions(tables, options):
  """Raises ValueError unless `tables` were computed with the α and ζ `options` ask for."""
  asked = (options.alpha, options.variance_over)
  given = (getattr(tables, "alpha", None), getattr(tables, "variance_over", None))
  if given != asked:
    raise ValueError(
      f"the quality tables were computed with alpha={given[0]!r}, variance_over={given[1]!r}; "
      f"the options ask for alpha={asked[0]!r}, variance_over={asked[1]!r}: compute them with "
      "quality(tensor, alpha=..., variance_over=...) as the options say"
    )


def _check_templates(templates):
  """Each template under its own motion's name: one given under another's would act for it."""
  misnamed = [
    f"{key!r} holds the {template.name!r} template"
    for key, template in templates.items()
    if getattr(template, "name", key) != key
  ]
  if misnamed:
    raise ValueError(f"templates must be keyed by their own motion: {'; '.join(misnamed)}")


class ComposerRunner:
  """One Composer world (a task with `motions`, `active`, `phase`, `directive`, `switch`)
  seen through the `SwitchingWorlds` interface, so a `UnifiedController` can drive it.

      runner = ComposerRunner(env)
      time_step = env.reset()
      controller.request(runner, 0, "canter")
      while not time_step.last():
        time_step = env.step(controller.act(runner)[0])
  """

  num_worlds = 1

  def __init__(self, env):
    self.env = env
    self.task = env.task

  @property
  def names(self):
    return tuple(m.name for m in self.task.motions)

  @property
  def periods(self):
    return np.array([m.period for m in self.task.motions])

  @property
  def control_timestep(self):
    return self.task.control_timestep

  @property
  def active(self):
    return np.array([self.task.active])

  @property
  def phase(self):
    return np.array([self.task.phase])

  @property
  def directive(self):
    return self.task.directive[None]  # a view: writes reach the task

  def observe(self):
    return self.task._observation(self.env.physics)[None]

  def switch(self, worlds, motion_ids, phases, directive=None):
    motion_id = int(np.asarray(motion_ids).reshape(-1)[0])
    phase = float(np.asarray(phases).reshape(-1)[0])
    if directive is not None:
      directive = np.asarray(directive, dtype=np.float64).reshape(-1, 2)[0]
    self.task.switch(motion_id, phase, directive)

  def groups(self, worlds=None):
    yield self.task.active, self.task.motion, np.array([0])

  def random_directive(self, motion_ids, rng=None):
    rng = rng or np.random.default_rng()
    out = np.zeros((len(motion_ids), 2))
    for row, motion_id in enumerate(motion_ids):
      low, high = directive_range(self.task.motions[int(motion_id)])
      out[row] = rng.uniform(low, high)
    return out
