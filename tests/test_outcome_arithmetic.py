"""The arithmetic that decides the figures, on planted trajectories (no physics, no networks).

`transitions.simulate` turns a watched horizon into (η, Δt, e, α); `success.evaluate_pairs`
turns trials into success rates. Both run here on fake worlds that replay planted per-step
results, so each number below is worked out by hand from the plan of its world.
"""

import types

import numpy as np
import pytest

from tmt_dmc.tensor import TransitionTensor, success, transitions
from tmt_dmc.tensor.quality import accuracy_samples, accuracy_window_steps, quality

DT = 0.025
GOOD, BAD = 0.05, 0.5  # pose errors either side of the 0.2 rad threshold


class _Motion:
  """A motion whose reference has every foot on the ground at every phase."""

  def __init__(self, name, period):
    self.name, self.period = name, period

  def foot_contacts(self, phase, speed=None):
    del speed  # one schedule at every speed, as a `Motion`'s
    return np.ones((len(np.atleast_1d(phase)), 4), dtype=bool)


class PlantedWorlds:
  """The `SwitchingWorlds` interface over planted per-step results.

  plan(world, arrived_steps, in_destination) -> (fell, pose_error, contacts agreeing,
  effort, control reward) of that world's step; `arrived_steps` counts its steps since its
  last switch (or reset).
  """

  def __init__(self, motions, num_worlds, plan, source_falls=()):
    self.motions = motions
    self.names = tuple(m.name for m in motions)
    self.periods = np.array([m.period for m in motions])
    self.num_worlds = num_worlds
    self.control_timestep = DT
    self.rng = np.random.default_rng(0)
    self.plan = plan
    self.source_falls = set(source_falls)  # worlds whose source falls before the switch
    self.active = np.zeros(num_worlds, dtype=np.int64)
    self.phase = np.zeros(num_worlds)
    self.directive = np.zeros((num_worlds, 2))
    self.arrived = np.zeros(num_worlds, dtype=np.int64)
    self.switched = np.zeros(num_worlds, dtype=bool)

  def reset_to_reference(self, worlds, motion_ids, phases, directive=None, noise=0.0):
    worlds = np.asarray(worlds)
    self.active[worlds] = motion_ids
    self.phase[worlds] = phases
    self.switched[worlds] = False

  def random_directive(self, motion_ids):
    return np.zeros((len(motion_ids), 2))

  def switch(self, worlds, motion_ids, phases, directive=None):
    worlds = np.atleast_1d(worlds)
    self.active[worlds] = motion_ids
    self.phase[worlds] = phases
    if directive is not None:
      self.directive[worlds] = directive
    self.arrived[worlds] = 0
    self.switched[worlds] = True

  def observe(self):
    return np.zeros((self.num_worlds, 8), dtype=np.float32)

  def groups(self, worlds=None):
    worlds = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds)
    for k, motion in enumerate(self.motions):
      chosen = worlds[self.active[worlds] == k]
      if len(chosen):
        yield k, motion, chosen

  def step(self, actions=None, measure="transition"):
    count = self.num_worlds
    out = {"fell": np.zeros(count, dtype=bool), "diverged": np.zeros(count, dtype=bool)}
    out.update(pose_error=np.full(count, BAD), contacts=np.ones((count, 4), dtype=bool))
    out.update(effort=np.zeros(count), control_reward=np.zeros(count))
    for world in range(count):
      if not self.switched[world]:
        out["fell"][world] = world in self.source_falls
        continue
      fell, pose, agree, effort, reward = self.plan(world, int(self.arrived[world]))
      out["fell"][world], out["pose_error"][world] = fell, pose
      out["contacts"][world, agree:] = False  # the feet past the first `agree` are off
      out["effort"][world], out["control_reward"][world] = effort, reward
    self.phase = (self.phase + DT / self.periods[self.active]) % 1.0
    self.arrived += self.switched
    return out

  def close(self):
    pass


class _Idle:
  """A template that does nothing: the planted worlds ignore actions."""

  def act(self, observation):
    return np.zeros((len(observation), 12))


# ---- transitions.simulate: Δt, e and α ---------------------------------------------------

# The destination's cycle is 0.1 s: a stability window of 4 steps. Its effort per cycle is 7.
SOURCE, DESTINATION = _Motion("src", 0.1), _Motion("dst", 0.1)
STEADY = {
  name: {"pose_error": 0.2, "contact_agreement": 0.75, "effort_per_cycle": 7.0}
  for name in ("src", "dst")
}


def _simulate_plan(world, step):
  """World 0 settles after 6 steps; 1 is stable at once; 2 falls at step 3; 3 tracks the
  pose at once but has two feet wrong until step 8; 4's source falls before the switch.
  Effort t + 1 and control reward 0.1 t at step t, for every world."""
  fell = world == 2 and step >= 3
  pose = BAD if (world == 0 and step < 6) else GOOD
  agree = 2 if (world == 3 and step < 8) else 4
  return fell, pose, agree, step + 1.0, 0.1 * step


def test_simulate_outcomes_follow_the_planted_trajectory():
  worlds = PlantedWorlds((SOURCE, DESTINATION), 5, _simulate_plan, source_falls={4})
  templates = {"src": _Idle(), "dst": _Idle()}
  outcome = transitions.simulate(
    worlds,
    templates,
    source=np.zeros(5, dtype=np.int64),
    source_phase=np.zeros(5),
    destination=np.ones(5, dtype=np.int64),
    destination_phase=np.zeros(5),
    steady=STEADY,
    warmup_s=0.05,
    horizon_s=0.5,
    destination_directive=np.zeros((5, 2)),
  )
  np.testing.assert_array_equal(outcome.alive, [True, True, False, True, False])
  np.testing.assert_array_equal(outcome.diverged, [False, False, False, False, True])
  np.testing.assert_array_equal(outcome.stable, [True, True, False, True, False])
  # Δt: from the switch to the first step of the first stable window. World 3's window
  # from step 6 holds two steps at half the feet and two at all: a mean agreement of 0.75.
  np.testing.assert_allclose(outcome.duration, [6 * DT, 0.0, np.nan, 6 * DT, np.nan])
  # e: effort summed up to the window, over the destination's per cycle; a transition
  # stable at once costs its first step (the floor effort[:max(f, 1)]).
  np.testing.assert_allclose(outcome.raw_effort[[0, 1, 3]], [21.0, 1.0, 21.0])
  np.testing.assert_allclose(outcome.effort[[0, 1, 3]], [3.0, 1.0 / 7.0, 3.0])
  # α as stored: the mean control reward over the 4-step window from the first stable step.
  np.testing.assert_allclose(outcome.accuracy, [0.75, 0.15, np.nan, 0.75, np.nan])
  assert transitions.stable_window_steps(DESTINATION.period, DT) == 4


def _planted_tensor(accuracy, metadata=None):
  """trot → canter and back, one cell: samples of the given stored accuracies (all alive,
  stable after 0.15 s at effort 3)."""
  tensor = TransitionTensor.empty(("trot", "canter"), 1, 1, len(accuracy), metadata=metadata)
  for m, n in (("trot", "canter"), ("canter", "trot")):
    tensor.set_samples(
      m,
      n,
      0,
      0,
      np.arange(len(accuracy)),
      alive=True,
      duration=0.15,
      effort=3.0,
      accuracy=accuracy,
    )
  return tensor


def test_alpha_sum_is_the_stored_mean_times_the_destination_window():
  # The shipped motions' windows: round(period / 25 ms), a second at most.
  trot_canter = _planted_tensor([0.75, 0.5])
  np.testing.assert_array_equal(accuracy_window_steps(trot_canter), [19, 18])
  summed = accuracy_samples(trot_canter, "sum")
  np.testing.assert_allclose(summed[0, 0, 1, 0], [0.75 * 18, 0.5 * 18])  # into the canter
  np.testing.assert_allclose(summed[1, 0, 0, 0], [0.75 * 19, 0.5 * 19])  # into the trot
  np.testing.assert_array_equal(accuracy_samples(trot_canter, "mean"), trot_canter.accuracy)
  # A tensor that records its windows (population writes them) is read by them; Γ is
  # α / e · exp(−Δt) with α the sum (world 0 of the planted trajectory: 3.0 = 0.75 × 4).
  recorded = _planted_tensor(
    [0.75, 0.5], {"accuracy": {"stored": "mean", "window_steps": {"trot": 4, "canter": 4}}}
  )
  tables = quality(recorded, alpha="sum")
  expected = (3.0 + 2.0) / 2 / 3.0 * np.exp(-0.15)
  assert tables.consolidated[0, 0, 1, 0] == pytest.approx(expected)
  assert quality(recorded, alpha="mean").consolidated[0, 0, 1, 0] == pytest.approx(expected / 4)
  # With β: ζ grows by the window squared, so ψ tells the two apart.
  spread = quality(recorded, alpha="sum").variance[0, 0, 1, 0]
  assert spread == pytest.approx(16 * quality(recorded, alpha="mean").variance[0, 0, 1, 0])
  with pytest.raises(ValueError, match="alpha must be one of"):
    quality(recorded, alpha="median")


def test_variance_over_alive_leaves_the_fallen_samples_out():
  tensor = TransitionTensor.empty(("trot", "canter"), 3, 3, 2)
  i, j, r = np.arange(3)[:, None, None], np.arange(3)[None, :, None], np.arange(2)[None, None]
  # Half the samples fall (Γ = 0); the alive ones all have Γ = 1 / e = 0.5.
  alive = np.broadcast_to(r == 0, (3, 3, 2))
  for m, n in (("trot", "canter"), ("canter", "trot")):
    tensor.set_samples(m, n, i, j, r, alive=alive, duration=0.0, effort=2.0, accuracy=1.0)
  every, alive_only = (
    quality(tensor, alpha="mean"),
    quality(tensor, alpha="mean", variance_over="alive"),
  )
  assert every.variance[0, 1, 1, 1] == pytest.approx(0.0625)  # 0 and 0.5, half each
  assert alive_only.variance[0, 1, 1, 1] == pytest.approx(0.0)
  assert alive_only.alive_fraction[0, 1, 1, 1] == pytest.approx(0.5)  # η(δ) keeps them all
  assert alive_only.stability[0, 1, 1, 1] == pytest.approx(0.5)


# ---- success.evaluate_pairs: settle within 3 s, alive 5 s later, invalid excluded ---------

STEPS_3S, STEPS_8S = round(3.0 / DT), round(8.0 / DT)


def _trial_plan(world, step):
  """Per trial, in steps since the switch: 0 stable at once; 1 stable from exactly 3 s;
  2 from one step later; 3 stable at once and falls at the last step of the 8 s; 4's
  source falls before the request; 5 is switched 1 s after the request, stable at once;
  6 never tracks the pose."""
  stable_from = {1: STEPS_3S, 2: STEPS_3S + 1, 6: 10**9}.get(world, 0)
  fell = world == 3 and step >= STEPS_8S - 1
  return fell, GOOD if step >= stable_from else BAD, 4, 0.0, 0.0


class DelayedController:
  """Switches each requested world after `delays[world]` of its steps, at phase 0."""

  def __init__(self, delays):
    self.delays, self.pending, self.steps = delays, {}, 0
    self.rng, self.templates = np.random.default_rng(0), {}

  def request(self, worlds, chosen, motion):
    for world in chosen:
      due = self.steps + self.delays.get(int(world), 0)
      self.pending[int(world)] = types.SimpleNamespace(
        due=due, destination=worlds.names.index(motion), directive=np.zeros(2)
      )

  def act(self, worlds):
    for world, request in list(self.pending.items()):
      if request.due <= self.steps:
        worlds.switch([world], request.destination, 0.0, request.directive)
        del self.pending[world]
    self.steps += 1
    return np.zeros((worlds.num_worlds, 12))


def test_evaluate_pairs_applies_the_success_rule(monkeypatch):
  from tmt_dmc import motions

  stand, sit = motions.get("stand"), motions.get("sit")
  made = []

  def planted(vocabulary, num_worlds, num_threads=None, seed=0):
    made.append(PlantedWorlds((stand, sit), num_worlds, _trial_plan, source_falls={4}))
    return made[-1]

  monkeypatch.setattr(success, "SwitchingWorlds", planted)
  steady = {name: STEADY["dst"] for name in ("stand", "sit")}
  controller = DelayedController({5: round(1.0 / DT)})
  result = success.evaluate_pairs(
    controller,
    ("stand", "sit"),
    trials=7,
    num_worlds=7,
    pairs=[("stand", "sit")],
    steady=steady,
    progress=False,
  )
  row = result["stand:sit"]
  # Trial 4 is invalid, out of the rate: 3 successes (0, 1, 5) of 6 valid trials.
  assert (row["trials"], row["invalid"]) == (6, 1)
  assert row["success_rate"] == pytest.approx(3 / 6)
  assert row["failures"] == {"fell": 1, "late": 1, "never_stable": 1}
  # Settling is timed from the request: 0 s, 3 s and 1 s (the late switch).
  assert row["mean_settle_s"] == pytest.approx((0.0 + 3.0 + 1.0) / 3)
