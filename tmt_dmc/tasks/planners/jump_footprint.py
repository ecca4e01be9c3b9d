"""The jump's footprint: where a switch from the run to the jump puts the feet down.

Measured in simulation (`measure_jump_footprint`: batched flat-ground run->jump switches at
every run phase, about 30 s a footprint on one CPU core), once per set of templates and
settings in a process (`footprint_of`), and kept on disk across processes in the folder
`use_cache_dir` names (the demo's, the viewer's and `tasks.evaluate`'s `--cache_dir`):
a file per footprint, named by the hash of what it depends on (the templates' content
hashes, the controller's tables and options, the measurement's settings and code), so
that a changed template or setting is measured afresh. `HoleJumpPlanner` times its jumps
from them.
"""

import contextlib
import copy
import dataclasses
import hashlib
import inspect
import json
import os
import sys

import mujoco
import numpy as np
from absl import logging

from tmt_dmc import motions, utils
from tmt_dmc.progress import bar as progress_bar
from tmt_dmc.sim import observations
from tmt_dmc.templates.robustness import flight_edges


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
  progress=None,
):
  """Runs `worlds` flat-ground run->jump switches at random run phases; a JumpFootprint.

  Each world runs `run_motion` for 2 s from a random phase, then switches at once (wait
  0, the destination phase the controller's table picks within `omega_range`), and its
  feet are followed through the jump's `flight`-th flight after the switch (1: the first)
  and a second after its landing. The controller is borrowed: its requests, clock,
  switch log and random state are as they were after. progress: a label for a progress
  bar of the control steps (None: no bar).
  """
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
  try:
    with _borrowed(controller):
      phases, ok, forward, contacts, feet_x = _switch_and_follow(
        controller,
        sim,
        names.index(run_motion),
        jump_motion,
        (run_speed, jump_speed),
        omega_range,
        int(flight) * jump.period + 1.5,
        seed,
        progress,
      )
  finally:
    sim.close()
  takeoff, landing = _flight_edges_per_world(contacts, feet_x, ok, int(flight))
  return JumpFootprint(
    **_means_by_cell(phases, ok, takeoff, landing, cells),
    trials=np.bincount(_cell_of(phases, cells), minlength=cells),
    run_speed=run_speed,
    jump_speed=jump_speed,
    flight=int(flight),
    switch_speed=float(forward.mean()),
  )


# What a measurement changes on the controller it borrows, put back after: a footprint read
# from the cache leaves the controller exactly as a measured one does.
_BORROWED = ("pending", "steps", "routes", "ramps", "_arrived", "switches", "rng")


@contextlib.contextmanager
def _borrowed(controller):
  """Runs the body with `controller`'s requests cleared, and puts back after what it held."""
  saved = {name: copy.deepcopy(getattr(controller, name)) for name in _BORROWED}
  controller.pending.clear()
  try:
    yield
  finally:
    for name, value in saved.items():
      setattr(controller, name, value)


def _switch_and_follow(
  controller, sim, run_id, jump_motion, speeds, omega_range, follow_s, seed, progress=None
):
  """Runs every world of `sim` 2 s in the run from a random phase, switches it to the jump
  at once, and follows it `follow_s` seconds; (run phases at the switch, still-up flags,
  forward speeds at the switch, foot contacts and feet x along the heading per step)."""
  from tmt_dmc.sim import rewards

  run_speed, jump_speed = speeds
  worlds = sim.num_worlds
  rng = np.random.default_rng(seed)
  every = np.arange(worlds)
  sim.reset_to_reference(
    every,
    np.full(worlds, run_id),
    rng.random(worlds),
    np.tile([run_speed, 0.0], (worlds, 1)),
    0.02,
  )
  dt = sim.control_timestep
  run_in, steps = round(2.0 / dt), round(follow_s / dt)
  counts = f"control steps of {worlds} worlds"
  bar = progress_bar(None, progress, counts, total=run_in + steps, disable=progress is None)
  for _ in range(run_in):
    sim.step(controller.act(sim))
    bar.update()
  phases = sim.phase.copy()
  ok = ~np.zeros(worlds, dtype=bool)
  start_xy = sim.physics.qpos[:, :2].copy()
  yaw = observations.yaw_of(sim.physics.qpos[:, 3:7])
  heading = np.stack([np.cos(yaw), np.sin(yaw)], -1)
  forward = np.sum(sim.physics.qvel[:, :2] * heading, axis=-1)
  controller.request(
    sim, every, jump_motion, directive=(jump_speed, 0.0), omega_range=omega_range, waits=[0]
  )
  index, feet_count = sim.index, sim.character.num_feet
  contacts = np.zeros((steps, worlds, feet_count), dtype=bool)
  feet_x = np.zeros((steps, worlds, feet_count))
  for step in range(steps):
    result = sim.step(controller.act(sim))
    ok &= ~(result["fell"] | result["diverged"])
    qpos = sim.physics.qpos
    feet = rewards.foot_positions_in_heading_frame(
      qpos[:, index.root_qpos], qpos[:, index.joint_qpos], sim.character
    )
    along = np.sum((qpos[:, :2] - start_xy) * heading, axis=-1)
    contacts[step] = result["contacts"]
    feet_x[step] = along[:, None] + feet[..., 0]
    bar.update()
  bar.close()
  return phases, ok, forward, contacts, feet_x


def _flight_edges_per_world(contacts, feet_x, ok, flight):
  """(take-off, landing) x of each world's `flight`-th flight (NaN where there is none,
  or where it lands behind its take-off; `ok` is cleared there)."""
  worlds = contacts.shape[1]
  takeoff = np.full(worlds, np.nan)
  landing = np.full(worlds, np.nan)
  for world in range(worlds):
    airborne = ~contacts[:, world].any(axis=-1)
    # A flight: a run of >= 4 airborne control steps (0.1 s); take the flight-th.
    runs = np.convolve(airborne, np.ones(4), mode="valid") >= 4
    begins = np.flatnonzero(runs & ~np.concatenate([[False], runs[:-1]]))
    if len(begins) < flight:
      ok[world] = False
      continue
    begin = int(begins[flight - 1])
    edges = flight_edges(contacts[:, world], feet_x[:, world], begin)
    # A flight whose first foot down lands behind the last to leave is a stumble the fall
    # test did not catch (a foot thrown back under the body), not a leap: a failed trial.
    if edges is None or edges[1] <= edges[0]:
      ok[world] = False
    else:
      takeoff[world], landing[world] = edges
  return takeoff, landing


def _cell_of(phases, cells):
  return np.floor(phases * cells + 0.5).astype(int) % cells


def _means_by_cell(phases, ok, takeoff, landing, cells):
  """Per run phase cell: mean take-off and landing, the gap's spread, the fraction alive."""
  cell = _cell_of(phases, cells)
  out = {key: np.full(cells, np.nan) for key in ("takeoff", "landing", "gap_spread", "alive")}
  for c in range(cells):
    chosen = cell == c
    good = chosen & ok & np.isfinite(takeoff)
    if chosen.any():
      out["alive"][c] = good.sum() / chosen.sum()
    if good.any():
      out["takeoff"][c] = takeoff[good].mean()
      out["landing"][c] = landing[good].mean()
      out["gap_spread"][c] = (landing[good] - takeoff[good]).std()
  return out


def footprint_summary(footprint, min_alive):
  """A measured jump footprint as JSON, with its widest gap (feet off to feet down) from a
  run phase that survives `min_alive`."""
  usable = np.nan_to_num(footprint.alive) >= min_alive
  gaps = np.where(usable, np.nan_to_num(footprint.gap, nan=-np.inf), -np.inf)
  return {
    "widest_gap_m": float(gaps.max()) if np.isfinite(gaps.max()) else None,
    "usable_run_phases": int(usable.sum()),
    "cells": footprint.cells,
    "alive": np.round(footprint.alive, 3).tolist(),
    "takeoff_m": np.round(footprint.takeoff, 3).tolist(),
    "landing_m": np.round(footprint.landing, 3).tolist(),
    "gap_m": np.round(footprint.gap, 3).tolist(),
    "run_speed": footprint.run_speed,
    "switch_speed": round(footprint.switch_speed, 3),
    "jump_speed": footprint.jump_speed,
    "flight": footprint.flight,
  }


_FOOTPRINTS = {}
# The programs' `--cache_dir` (the demo, the viewer, `tasks.evaluate`).
DEFAULT_CACHE_DIR = "out/cache"
CACHE_DIR_HELP = (
  "Where the planners keep what they measure of the templates (the hole jump's footprints: "
  "a minute or two on the first plan), named by the templates' hashes; '' keeps nothing."
)
# The folder footprints are kept in across processes (None: this process only).
_CACHE = {"folder": None}
# The footprint's arrays and numbers, as a cache file holds them.
_ARRAYS = ("takeoff", "landing", "gap_spread", "alive", "trials")
_NUMBERS = ("run_speed", "jump_speed", "flight", "switch_speed")


def use_cache_dir(folder):
  """Keeps the footprints `footprint_of` measures in `folder` and reads them back from it in
  later processes (None: in this process only). Returns the folder used before."""
  before, _CACHE["folder"] = _CACHE["folder"], None if folder is None else os.fspath(folder)
  return before


def _digest(*parts):
  digest = hashlib.sha256()
  for part in parts:
    digest.update(part if isinstance(part, bytes) else str(part).encode())
  return digest.hexdigest()


def _planning_digest(controller):
  """A hash of what the controller plans a request from: its tables and its options."""
  tables = []
  for held in (controller.tables, *(getattr(controller, "speed_tables", None) or [])):
    if held is not None:
      tables.append(np.ascontiguousarray(held.table(controller.selection)).tobytes())
  return _digest(repr(getattr(controller, "options", None)), controller.selection, *tables)


def _source_digest():
  """A hash of this module's source: a change to the measurement misses the cache."""
  try:
    return _digest(inspect.getsource(sys.modules[__name__]))
  except (OSError, TypeError):  # no source to read (a frozen install): the package's version
    from tmt_dmc import __version__

    return __version__


def footprint_key(controller, settings):
  """What a measured footprint depends on, as JSON-ready values: the templates' content
  hashes, the controller's tables and options, the measurement's `settings` and its code
  (this module's source and MuJoCo's version)."""
  return {
    "templates": {name: t.content_hash for name, t in controller.templates.items()},
    "planning": _planning_digest(controller),
    "settings": settings,
    "code": _source_digest(),
    "mujoco": mujoco.__version__,
  }


def cache_path(folder, key):
  """The cache file of a footprint of `key` in `folder`."""
  name = _digest(json.dumps(key, sort_keys=True))[:20]
  return os.path.join(folder, f"jump_footprint_{name}.npz")


def save_cached(path, footprint, key):
  """Writes `footprint` and its `key` to `path` (numpy arrays, no pickle), atomically."""
  arrays = {name: np.asarray(getattr(footprint, name)) for name in _ARRAYS + _NUMBERS}
  arrays["key"] = np.array(json.dumps(key, sort_keys=True))
  with utils.atomic_path(path) as temporary:
    np.savez(temporary, **arrays)


def load_cached(path, key):
  """The footprint cached at `path` for `key`; None where there is none, or the file is
  unreadable or of another key."""
  if not os.path.exists(path):
    return None
  try:
    arrays = utils.read_npz(path, "a cached jump footprint")
    if str(arrays["key"]) != json.dumps(key, sort_keys=True):
      return None
    numbers = {name: arrays[name].item() for name in _NUMBERS}
    return JumpFootprint(**{name: arrays[name] for name in _ARRAYS}, **numbers)
  except (ValueError, KeyError) as error:
    logging.warning("ignoring the cached jump footprint %s: %s", path, error)
    return None


def footprint_of(
  controller,
  run_motion,
  jump_motion,
  run_speed,
  jump_speed,
  omega_range,
  flight=1,
  worlds=512,
  progress=None,
):
  """`measure_jump_footprint`, once per set of templates and settings in a process, and
  once for all processes where `use_cache_dir` names a folder. progress: the measurement's
  progress bar's label (None: no bar)."""
  settings = {
    "run_motion": run_motion,
    "jump_motion": jump_motion,
    "run_speed": float(run_speed),
    "jump_speed": float(jump_speed),
    "omega_range": [float(x) for x in np.round(omega_range, 6)],
    "flight": int(flight),
    "worlds": int(worlds),
  }
  key = footprint_key(controller, settings)
  memo = json.dumps(key, sort_keys=True)
  if memo in _FOOTPRINTS:
    return _FOOTPRINTS[memo]
  folder = _CACHE["folder"]
  path = cache_path(folder, key) if folder else None
  footprint = load_cached(path, key) if path else None
  if footprint is None:
    footprint = measure_jump_footprint(
      controller,
      run_motion,
      jump_motion,
      run_speed,
      jump_speed,
      omega_range,
      flight=flight,
      worlds=worlds,
      progress=progress,
    )
    if path:
      try:
        save_cached(path, footprint, key)
      except OSError as error:  # a full or read-only disk costs the next run, not this one
        logging.warning("could not keep the jump footprint in %s: %s", path, error)
  else:
    logging.info("jump footprint read from %s", path)
  _FOOTPRINTS[memo] = footprint
  return footprint
