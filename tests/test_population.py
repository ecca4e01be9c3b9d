"""Population of the transition tensor, the unified controller and the transition protocol.

Tiny untrained templates stand in for trained ones: these tests check the machinery
(determinism, resume, switching at the planned step), not the templates' quality.
"""

import copy
import dataclasses
import json
import os
import subprocess
import sys
import types

import numpy as np
import pytest

from tmt_dmc.sim import observations
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.templates import TemplateController, checkpoint, ppo
from tmt_dmc.tensor import population, storage, success, transitions
from tmt_dmc.tensor.quality import quality
from tmt_dmc.tensor.transition_tensor import TransitionTensor
from tmt_dmc.unified import UnifiedController, UnifiedOptions

VOCABULARY = ("stand", "sit")


@pytest.fixture(scope="module")
def templates(make_tiny_templates):
  return make_tiny_templates(VOCABULARY)


@pytest.fixture(scope="module")
def populate(tiny_population):
  """`population.populate` of VOCABULARY on the tiny grid, with `changes` to its config."""

  def run(templates, path=None, **changes):
    config = dataclasses.replace(tiny_population, **changes)
    return population.populate(templates, VOCABULARY, config, path=path)

  return run


@pytest.fixture(scope="module")
def populated(templates, populate):
  return populate(templates)


@pytest.fixture
def tiny_tensor(populated):
  """The tiny grid populated with the default config, once for the module (population is
  deterministic: the first test checks it); each test gets its own copy to change."""
  return copy.deepcopy(populated)


def test_population_is_deterministic_and_resumable(templates, tmp_path, populate, tiny_tensor):
  whole = tiny_tensor
  assert whole.is_complete()
  path = str(tmp_path / "tensor.npz")
  partial = populate(templates, path=path, max_chunks=2)  # "killed" after two of four chunks
  assert 0.0 < partial.fill_fraction() < 1.0
  resumed = populate(templates, path=path)
  assert resumed.is_complete()
  for field in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    np.testing.assert_array_equal(getattr(resumed, field), getattr(whole, field), err_msg=field)
  loaded = storage.load(path, expected_templates={n: t.content_hash for n, t in templates.items()})
  np.testing.assert_array_equal(loaded.effort, whole.effort)
  assert set(loaded.metadata["steady_state"]) == set(VOCABULARY)
  # What `accuracy` holds and over how many steps (stand and sit: 1 s of their 2 s cycles),
  # so that quality(alpha="sum") is the mean times the window.
  assert loaded.metadata["accuracy"] == {"stored": "mean", "window_steps": {"stand": 40, "sit": 40}}
  # Its cost adds up over the killed and the resumed run.
  assert loaded.metadata["population_wall_s"] > partial.metadata["population_wall_s"] > 0.0


def test_source_jitter_population_is_recorded_and_resumes_only_as_itself(
  templates, tmp_path, populate, tiny_tensor
):
  path = str(tmp_path / "tensor.npz")
  partial = populate(templates, path=path, max_chunks=1, source_jitter=True)
  assert partial.metadata["source_jitter"] is True
  with pytest.raises(ValueError, match=r"source_jitter \(--source_jitter\): the file.s True"):
    populate(templates, path=path)
  jittered = populate(templates, path=path, source_jitter=True)
  assert jittered.is_complete()
  plain = tiny_tensor
  assert plain.metadata["source_jitter"] is False
  assert not np.array_equal(jittered.effort, plain.effort, equal_nan=True)


def test_worker_threads_give_the_same_tensor(templates, populate):
  # Chunks run concurrently on two worker threads, finishing in any order: the tensor
  # must be the one a single worker makes.
  single = populate(templates, workers=1, num_threads=1)
  threaded = populate(templates, workers=2, num_threads=2)
  assert threaded.is_complete()
  for field in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    np.testing.assert_array_equal(getattr(threaded, field), getattr(single, field), err_msg=field)


def test_resume_refuses_other_templates(templates, tmp_path, populate):
  path = str(tmp_path / "tensor.npz")
  populate(templates, path=path, max_chunks=1)
  swapped = {"stand": templates["sit"], "sit": templates["stand"]}
  with pytest.raises(ValueError, match="other templates"):
    populate(swapped, path=path)


def test_first_stable_step_finds_the_first_calm_cycle():
  steps, worlds = 12, 2
  pose = np.full((steps, worlds), 0.5)
  pose[4:8, 0] = 0.05  # world 0: calm from step 4 for 4 steps
  contacts = np.ones((steps, worlds, 4), dtype=bool)
  first = transitions.first_stable_step(pose, contacts, contacts, np.array([4, 4]))
  np.testing.assert_array_equal(first, [4, -1])
  # Contacts out of step with the reference are not stable either.
  first = transitions.first_stable_step(pose, contacts, ~contacts, np.array([4, 4]))
  np.testing.assert_array_equal(first, [-1, -1])
  # Thresholds per step (a speed directive raised after the switch): each step is held
  # to its own; constant ones give the per-world answer.
  per_world = np.array([0.1, 0.1])
  per_step = np.tile(per_world, (steps, 1))
  for thresholds in (per_world, per_step):
    first = transitions.first_stable_step(pose, contacts, contacts, np.array([4, 4]), thresholds)
    np.testing.assert_array_equal(first, [4, -1])
  pose[8:12, 1] = 0.3  # world 1 calm only by a looser threshold, asked from step 8 on
  per_step[8:, 1] = 0.4
  first = transitions.first_stable_step(pose, contacts, contacts, np.array([4, 4]), per_step)
  np.testing.assert_array_equal(first, [4, 8])
  per_step[9, 1] = 0.1  # one step of the cycle still held to the strict one
  first = transitions.first_stable_step(pose, contacts, contacts, np.array([4, 4]), per_step)
  np.testing.assert_array_equal(first, [4, -1])
  # A cycle's contact agreement is held to the strictest threshold within it.
  agreement = np.full((steps, worlds), 0.5)
  half = contacts.copy()
  half[..., :2] = False  # agreement 0.5 everywhere
  first = transitions.first_stable_step(pose, half, contacts, np.array([4, 4]), 0.1, agreement)
  np.testing.assert_array_equal(first, [4, -1])
  agreement[6, 0] = 0.9
  first = transitions.first_stable_step(pose, half, contacts, np.array([4, 4]), 0.1, agreement)
  np.testing.assert_array_equal(first, [-1, -1])


def test_controller_switches_at_the_planned_step(templates, tiny_tensor):
  tensor = tiny_tensor
  tables = quality(tensor)
  # Plant a best cell: source phase 0.5 -> destination phase 0.5.
  tables.quality[:] = 0.0
  tables.quality[0, 1, 1, 1] = 1.0
  controller = UnifiedController(templates, tables=tables, options=UnifiedOptions(max_wait_s=2.0))
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  worlds.reset_to_reference([0], 0, 0.0)
  controller.request(worlds, 0, "sit")
  status = controller.status(worlds, 0)
  assert status["pending"]["destination"] == "sit"
  wait = status["pending"]["in_steps"]
  # With 2 cells, phases in [0.25, 0.75) fall in cell 1 (phi = 0.5, the nearest cell);
  # stand's 2 s cycle reaches 0.25 after 0.5 s: 20 control steps.
  assert wait == 20
  for _ in range(wait):
    worlds.step(controller.act(worlds))
    assert worlds.names[worlds.active[0]] == "stand"
  worlds.step(controller.act(worlds))
  assert worlds.names[worlds.active[0]] == "sit"
  step, world, source, destination, source_phase, destination_phase = controller.switches[-1]
  assert (source, destination) == (0, 1) and abs(source_phase - 0.25) < 1e-9
  assert destination_phase == 0.5
  with pytest.raises(ValueError, match="unknown motion"):
    controller.request(worlds, 0, "gallop")
  worlds.close()


def test_waits_restrict_when_the_controller_switches(templates, tiny_tensor):
  tensor = tiny_tensor
  tables = quality(tensor)
  tables.quality[:] = 0.0
  tables.quality[0, 1, 1, 1] = 1.0  # best at wait 20 (see above), second best elsewhere
  tables.quality[0, 0, 1, 0] = 0.5
  controller = UnifiedController(templates, tables=tables, options=UnifiedOptions(max_wait_s=2.0))
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  worlds.reset_to_reference([0], 0, 0.0)
  # Only waits 3 and 5 allowed: both in cell 0, the earliest of the best is taken.
  controller.request(worlds, 0, "sit", waits=[5, 3])
  pending = controller.status(worlds, 0)["pending"]
  assert pending["in_steps"] == 3 and pending["destination_phase"] == 0.0
  for _ in range(4):
    worlds.step(controller.act(worlds))
  assert worlds.names[worlds.active[0]] == "sit"
  assert abs(controller.switches[-1][4] - 3 * 0.025 / 2.0) < 1e-9
  worlds.reset_to_reference([0], 0, 0.0)
  with pytest.raises(ValueError, match="waits must be non-empty control steps within 0..80"):
    controller.request(worlds, 0, "sit", waits=[81])
  worlds.close()


def test_controller_drives_a_composer_task_the_same_way(templates, tiny_tensor):
  """One controller, two runners: in Composer it switches at the same step and phase."""
  from tmt_dmc.tasks import imitation
  from tmt_dmc.unified import ComposerRunner

  tensor = tiny_tensor
  tables = quality(tensor)
  tables.quality[:] = 0.0
  tables.quality[0, 1, 1, 1] = 1.0
  env = imitation.imitation(list(VOCABULARY), random_state=0, start_phase=0.0)
  runner = ComposerRunner(env)
  time_step = env.reset()
  controller = UnifiedController(templates, tables=tables, options=UnifiedOptions(max_wait_s=2.0))
  controller.request(runner, 0, "sit", directive=[0.0, 0.0])
  assert controller.status(runner)["pending"]["in_steps"] == 20
  for _ in range(21):
    time_step = env.step(controller.act(runner)[0])
  assert env.task.motion.name == "sit"
  _, _, source, destination, source_phase, destination_phase = controller.switches[-1]
  assert (source, destination) == (0, 1) and abs(source_phase - 0.25) < 1e-9
  assert abs(env.task.phase - (0.5 + 0.025 / 2.0)) < 1e-9  # one step after omega* = 0.5
  assert time_step.observation["observation"].shape == (observations.SIZE,)
  env.close()


def test_cautious_selection_follows_its_own_table(templates, tiny_tensor):
  tables = quality(tiny_tensor)
  # Q and Q̃ disagree: Q's best is the cell at wait 20 (above), Q̃'s the one at once.
  tables.quality[:] = 0.0
  tables.quality[0, 1, 1, 1] = 1.0
  tables.cautious_quality[:] = 0.0
  tables.cautious_quality[0, 0, 1, 0] = 1.0
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  for selection, steps, omega in (("quality", 20, 0.5), ("cautious", 0, 0.0)):
    controller = UnifiedController(
      templates, tables=tables, options=UnifiedOptions(selection=selection, max_wait_s=2.0)
    )
    worlds.reset_to_reference([0], 0, 0.0)
    controller.request(worlds, 0, "sit")
    pending = controller.status(worlds, 0)["pending"]
    assert (pending["in_steps"], pending["destination_phase"]) == (steps, omega), selection


def test_evaluation_reports_every_pair(templates):
  controller = UnifiedController(templates, options=UnifiedOptions(selection="random", seed=0))
  result = success.evaluate_pairs(
    controller,
    VOCABULARY,
    trials=3,
    num_worlds=4,
    warmup_s=0.25,
    settle_s=1.0,
    hold_s=0.5,
    progress=False,
  )
  assert set(result) == {"stand:sit", "sit:stand"}
  for row in result.values():
    assert row["trials"] + row["invalid"] == 3
    assert row["success_by_speed"] is None  # stand and sit hold still
    # Every failed trial has exactly one reason, and the rate is the rest over the valid
    # trials (the rule itself, on planted trials: tests/test_outcome_arithmetic.py).
    succeeded = row["trials"] - sum(row["failures"].values())
    if row["trials"] == 0:
      assert row["success_rate"] is None and succeeded == 0
    else:
      assert row["success_rate"] == succeeded / row["trials"]


def test_success_by_speed_splits_trials_over_the_destination_speed_range():
  from tmt_dmc import motions

  # The jump's range is 0.75-1.25 x its speed; trials fail only in the top quarter.
  jump = motions.get("jump")
  speed = np.linspace(0.75, 1.25, 40) * jump.speed
  succeeded = speed < 1.125 * jump.speed
  rows = success.success_by_speed(succeeded, speed, jump)
  assert [row["trials"] for row in rows] == [10, 10, 10, 10]
  assert [row["success_rate"] for row in rows] == [1.0, 1.0, 1.0, 0.0]
  assert rows[0]["speed"][0] == round(0.75 * jump.speed, 3)
  assert success.success_by_speed(succeeded[:0], speed[:0], jump)[0]["success_rate"] is None


def test_value_strategy_switches_at_the_best_value(templates):
  from tmt_dmc.unified import VALUE_PHASES

  controller = UnifiedController(
    templates, options=UnifiedOptions(selection="value", value_ratio=0.0, seed=0)
  )
  worlds = SwitchingWorlds(VOCABULARY, 2, seed=0)
  worlds.reset_to_reference([0, 1], 0, 0.0)
  controller.request(worlds, [0, 1], "sit", directive=[0.0, 0.0])
  rows = np.repeat(worlds.observe()[:1], VALUE_PHASES, axis=0)
  angle = 2 * np.pi * np.arange(VALUE_PHASES) / VALUE_PHASES
  rows[:, observations.SLICES["phase"]] = np.stack([np.sin(angle), np.cos(angle)], -1)
  rows[:, observations.SLICES["directive"]] = 0.0
  expected = np.argmax(templates["sit"].value(rows)) / VALUE_PHASES
  worlds.step(controller.act(worlds))
  assert [worlds.names[a] for a in worlds.active] == ["sit", "sit"]
  switch = next(s for s in controller.switches if s[1] == 0)
  assert switch[5] == expected
  # An unreachable threshold waits the whole max_wait_s, then switches anyway.
  patient = UnifiedController(
    templates, options=UnifiedOptions(selection="value", value_threshold=1e9, max_wait_s=0.25)
  )
  worlds.reset_to_reference([0, 1], 0, 0.0)
  patient.request(worlds, [0], "sit")
  for _ in range(10):
    worlds.step(patient.act(worlds))
    assert worlds.names[worlds.active[0]] == "stand"
  worlds.step(patient.act(worlds))
  assert worlds.names[worlds.active[0]] == "sit"
  worlds.close()


def test_value_strategy_waits_for_its_peak_over_the_last_source_cycle(templates, monkeypatch):
  """value_ratio: once a whole source cycle has been watched, switch at the first step whose
  best V is within the ratio of the last cycle's maximum (planted values, a 10-step cycle)."""
  cycle = [1.0, 2.0, 3.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  planted = cycle + [1.0, 2.0, 2.8, 3.0] + [1.0] * 40

  def switch_step(ratio):
    controller = UnifiedController(
      templates, options=UnifiedOptions(selection="value", value_ratio=ratio, max_wait_s=1.0)
    )
    calls = iter(range(len(planted)))

    def best_values(runner, observation, worlds):
      k = next(calls)
      return np.full(len(worlds), planted[k]), np.full(len(worlds), k / 100.0)

    monkeypatch.setattr(controller, "_best_values", best_values)
    worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
    worlds.periods = np.array([10 * worlds.control_timestep, 2.0])  # the stand's clock: 10 steps
    worlds.reset_to_reference([0], 0, 0.0)
    controller.request(worlds, [0], "sit", directive=[0.0, 0.0])
    while not controller.switches:
      worlds.step(controller.act(worlds))
    worlds.close()
    step, _, _, _, _, omega = controller.switches[0]
    assert omega == step / 100.0  # the best omega of the step it fired at
    return step

  assert switch_step(0.0) == 0  # at once
  # Step 12: the first cycle's 3.0 has left the window, and 2.8 is its new maximum.
  assert switch_step(0.95) == 12
  assert switch_step(1.0) == 12
  # 0.5: the first step after a whole cycle whose value is at least half the peak (1.5).
  assert switch_step(0.5) == 11
  # Values halving at every step never come within 0.95 of the last cycle's peak: it
  # switches at max_wait_s (40 steps) anyway.
  planted[10:] = list(0.5 ** np.arange(len(planted) - 10))
  assert switch_step(0.95) == 40


def test_alive_threshold_picks_only_cells_whose_neighbourhood_is_alive_enough(templates):
  # The tiny population's 2×2 grid, filled by hand: only the planted tables below count.
  tensor = TransitionTensor.empty(VOCABULARY, 2, 2, 2)
  for m, n in tensor.pairs():
    tensor.set_samples(m, n, 0, 0, 0, alive=True, duration=0.1, effort=1.0, accuracy=1.0)
  tables = quality(tensor)
  tables.quality[:] = 0.0
  tables.alive_fraction[:] = 0.5
  tables.quality[0, 1, 1, 1] = 1.0  # the best Q, in a neighbourhood alive half the time
  tables.quality[0, 0, 1, 0] = 0.5  # the next best, alive 0.95
  tables.alive_fraction[0, 0, 1, 0] = 0.95
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  picks = {}
  for threshold in (None, 0.9, 0.96):
    options = UnifiedOptions(alive_threshold=threshold, max_wait_s=2.0)
    controller = UnifiedController(templates, tables=tables, options=options)
    worlds.reset_to_reference([0], 0, 0.0)
    controller.request(worlds, 0, "sit")
    pending = controller.status(worlds, 0)["pending"]
    picks[threshold] = (pending["in_steps"], pending["destination_phase"])
  worlds.close()
  assert picks[None] == (20, 0.5)
  assert picks[0.9] == (0, 0.0)
  # No cell within reach clears 0.96: the pick without the threshold.
  assert picks[0.96] == (20, 0.5)


def test_route_goes_through_a_reliable_intermediate(templates, tmp_path, tiny_run, tiny_population):
  """stand -> sit directly is unreliable in these planted tables; stand -> trot -> sit is not."""
  vocabulary = ("stand", "sit", "trot")
  config = templates["stand"].config.replace(motion="trot")
  trot = TemplateController(ppo.train(config, str(tmp_path), tiny_run(64)))
  controllers = dict(templates, trot=trot)
  grid = dataclasses.replace(tiny_population, repetitions=1, seed=0, num_worlds=12, horizon_s=0.5)
  tensor = population.populate(controllers, vocabulary, grid)
  tables = quality(tensor)
  tables.quality[:] = 0.5
  tables.alive_fraction[:] = 1.0
  tables.alive_fraction[0, :, 1, :] = 0.1  # stand -> sit survives 1 in 10
  controller = UnifiedController(controllers, tables=tables, options=UnifiedOptions(route=True))
  worlds = SwitchingWorlds(vocabulary, 1, seed=0)
  worlds.reset_to_reference([0], 0, 0.0)
  controller.request(worlds, 0, "sit", directive=[0.0, 0.0])
  visited = [worlds.names[worlds.active[0]]]
  for _ in range(200):
    worlds.step(controller.act(worlds))
    name = worlds.names[worlds.active[0]]
    if name != visited[-1]:
      visited.append(name)
  assert visited == ["stand", "trot", "sit"]
  # A route cut short (a new batch of episodes in the same worlds) must not resume there.
  worlds.reset_to_reference([0], 0, 0.0)
  controller.request(worlds, 0, "sit", directive=[0.0, 0.0])
  assert controller.routes  # sit still to come after trot
  controller.clear_requests()
  worlds.reset_to_reference([0], 2, 0.0)  # a fresh episode in trot, nothing asked
  for _ in range(200):
    worlds.step(controller.act(worlds))
  assert worlds.names[worlds.active[0]] == "trot"
  assert not controller.pending and not controller.routes
  # Without routing, the same request goes straight to sit.
  direct = UnifiedController(controllers, tables=tables, options=UnifiedOptions(route=False))
  worlds.reset_to_reference([0], 0, 0.0)
  direct.request(worlds, 0, "sit")
  assert direct.pending[0].destination == 1
  worlds.close()


def test_speed_ramp_raises_the_directive_from_the_walkers_own_speed(templates, tmp_path, tiny_run):
  config = templates["stand"].config.replace(motion="trot")
  trot = TemplateController(ppo.train(config, str(tmp_path), tiny_run(64)))
  controllers = dict(templates, trot=trot)
  with pytest.raises(ValueError, match="speed_ramp"):
    UnifiedController(controllers, options=UnifiedOptions(selection="random", speed_ramp=0.0))
  controller = UnifiedController(
    controllers, options=UnifiedOptions(selection="random", speed_ramp=1.0)
  )
  worlds = SwitchingWorlds(("stand", "trot"), 1, seed=0)
  worlds.reset_to_reference([0], 0, 0.0)  # standing still
  controller.request(worlds, 0, "trot", directive=[1.2, 0.1])
  worlds.step(controller.act(worlds))  # the switch fires at once (random timing)
  assert worlds.names[worlds.active[0]] == "trot"
  # Starts at the trot's slowest directive (0.75 m/s), not at the 1.2 asked.
  assert worlds.directive[0, 0] == pytest.approx(0.75)
  assert worlds.directive[0, 1] == pytest.approx(0.1)  # the turning rate is not ramped
  dt = worlds.control_timestep
  for k in range(1, 40):
    worlds.step(controller.act(worlds))
    assert worlds.directive[0, 0] == pytest.approx(min(1.2, 0.75 + k * dt))
  assert not controller.ramps
  # A new request replaces a ramp in progress.
  controller.request(worlds, 0, "stand")
  worlds.step(controller.act(worlds))
  controller.request(worlds, 0, "trot", directive=[1.25, 0.0])
  worlds.step(controller.act(worlds))
  assert controller.ramps
  controller.request(worlds, 0, "trot", directive=[1.0, 0.0])
  assert not controller.ramps and worlds.directive[0, 0] == 1.0
  worlds.close()


@pytest.mark.skipif(
  not all(os.path.exists(checkpoint.shipped_path(m)) for m in ("trot", "canter")),
  reason="runs the shipped trot and canter templates",
)
def test_build_command_line_writes_a_complete_tensor(tmp_path):
  out = tmp_path / "tc.npz"
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.tensor.build",
    "--vocab=trot,canter",
    "--cells=2",
    "--repetitions=1",
    "--num_worlds=8",
    "--steady_worlds=8",
    "--warmup_s=0.5",
    "--horizon_s=2.0",
    f"--out={out}",
  ]
  result = subprocess.run(
    command, capture_output=True, text=True, timeout=300, env=dict(os.environ, OMP_NUM_THREADS="1")
  )
  assert result.returncode == 0, result.stderr[-2000:]
  assert json.loads(result.stdout[result.stdout.index("{") :])["fill_fraction"] == 1.0
  tensor = storage.load(str(out))
  assert tensor.is_complete()
  # (Asked for the verified selection before any verification exists, tensor.evaluate
  # says what to run: test_failure_behaviour's table, in its process.)
  # Its best cells verified on fresh samples, written next to it.
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.tensor.verify",
    "--vocab=trot,canter",
    f"--tensor={out}",
  ]
  command += ["--repetitions=2", "--max_cells=1", "--num_worlds=8", f"--plot={tmp_path / 'v.png'}"]
  result = subprocess.run(
    command, capture_output=True, text=True, timeout=300, env=dict(os.environ, OMP_NUM_THREADS="1")
  )
  assert result.returncode == 0, result.stderr[-2000:]
  summary, _ = json.JSONDecoder().raw_decode(result.stdout[result.stdout.index("{\n") :])
  assert summary["samples"] == 2 * 2 and summary["rounds"] == 1
  fresh = storage.load(str(tmp_path / "tc_verified.npz"))
  assert fresh.metadata["verifies"] == tensor.fingerprint()
  assert quality(tensor, verification=fresh).verified.sum() == 2
  assert (tmp_path / "v.png").stat().st_size > 10_000


def test_thresholds_by_speed_hold_each_speed_to_its_own_tracking():
  # The shipped trot (a moving motion) and a stand: binned thresholds for the trot only,
  # each bin from the worlds run at speeds inside it; one bin is the plain measure.
  from tmt_dmc import templates as shipped
  from tmt_dmc.sim.env import directive_range

  loaded = {name: shipped.load(name) for name in ("trot", "stand")}
  plain = transitions.steady_state(
    loaded, ("trot", "stand"), num_worlds=8, seconds=2.5, speed_bins=1
  )
  assert "speed_edges" not in plain["trot"]
  default = transitions.steady_state(loaded, ("trot", "stand"), num_worlds=8, seconds=2.5)
  assert len(default["trot"]["pose_error_by_speed"]) == transitions.STEADY_SPEED_BINS
  binned = transitions.steady_state(
    loaded, ("trot", "stand"), num_worlds=8, seconds=2.5, speed_bins=2
  )
  low, high = directive_range(loaded["trot"].motion)
  np.testing.assert_allclose(
    binned["trot"]["speed_edges"], [low[0], (low[0] + high[0]) / 2, high[0]]
  )
  assert len(binned["trot"]["pose_error_by_speed"]) == 2
  assert "speed_edges" not in binned["stand"]  # it holds still: nothing to bin
  with pytest.raises(ValueError, match="speed_bins"):
    transitions.steady_state(loaded, ("trot",), speed_bins=0)

  # thresholds_of picks each world's bin by its speed (edges clip to the end bins).
  steady = {
    "trot": {
      "pose_error": 0.2,
      "contact_agreement": 0.75,
      "speed_edges": [1.0, 2.0, 3.0],
      "pose_error_by_speed": [0.21, 0.31],
      "contact_agreement_by_speed": [0.7, 0.6],
    },
    "stand": {"pose_error": 0.25, "contact_agreement": 0.8},
  }
  names = ("trot", "stand")
  pose, agreement = transitions.thresholds_of(
    steady, names, np.array([0, 0, 0, 0, 1]), speed=[0.5, 1.5, 2.5, 3.5, 0.0]
  )
  np.testing.assert_allclose(pose, [0.21, 0.21, 0.31, 0.31, 0.25])
  np.testing.assert_allclose(agreement, [0.7, 0.7, 0.6, 0.6, 0.8])
  pose, _ = transitions.thresholds_of(steady, names, np.array([0, 1]))
  np.testing.assert_allclose(pose, [0.2, 0.25])  # without speeds: the whole range's


def test_evaluate_command_line_pairs_are_checked():
  parse_pairs = success.parse_pairs
  assert parse_pairs(None, VOCABULARY) is None
  assert parse_pairs(["stand:sit", "sit:stand"], VOCABULARY) == [("stand", "sit"), ("sit", "stand")]
  for bad in ("stand", "stand:stand", "stand:gallop", "stand:sit:stand"):
    with pytest.raises(ValueError, match="--pairs takes source:destination"):
      parse_pairs([bad], VOCABULARY)


def _verify(templates, tensor, path=None, **kwargs):
  from tmt_dmc.tensor import resampling

  settings = dict(repetitions=3, seed=11, max_cells=3, cells_per_round=2, num_worlds=4)
  settings.update(kwargs)
  return resampling.verify(templates, tensor, path=path, progress=False, **settings)


def test_verification_is_deterministic_resumable_and_verifies_each_argmax(
  templates, tmp_path, tiny_tensor
):
  tensor = tiny_tensor
  whole = _verify(templates, tensor)
  tables = quality(tensor, verification=whole)
  for m, n in ((0, 1), (1, 0)):
    i, j = np.unravel_index(np.argmax(tables.verified_quality[m, :, n, :]), (2, 2))
    # Done: the pair's argmax is verified, or its budget of cells is spent.
    assert tables.verified[m, i, n, j] or tables.verified[m, :, n, :].sum() == 3
  assert whole.metadata["rounds"] >= 1
  # Fresh samples, not the tensor's own: the seed differs.
  cells = tables.verified
  assert not np.array_equal(
    whole.effort[cells][..., :2], tensor.effort[cells][..., :2], equal_nan=True
  )
  path = str(tmp_path / "verified.npz")
  partial = _verify(templates, tensor, path=path, max_chunks=2)  # "killed" mid-round
  assert partial.metadata["rounds"] == 0 and partial.metadata["pending"]
  assert 0 < partial.filled.sum() < whole.filled.sum()
  resumed = _verify(templates, tensor, path=path)
  for field in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    np.testing.assert_array_equal(getattr(resumed, field), getattr(whole, field), err_msg=field)
  with pytest.raises(ValueError, match="made with"):
    _verify(templates, tensor, path=path, seed=12)
  with pytest.raises(ValueError, match="other templates"):
    _verify({"stand": templates["sit"], "sit": templates["stand"]}, tensor, path=path)


def test_verified_selection_follows_its_own_table(templates, tiny_tensor):
  tensor = tiny_tensor
  fresh = _verify(templates, tensor)
  tables = quality(tensor, verification=fresh)
  tables.verified_quality[:] = 0.0
  tables.verified_quality[0, 1, 1, 1] = 1.0
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  controller = UnifiedController(
    templates, tables=tables, options=UnifiedOptions(selection="verified", max_wait_s=2.0)
  )
  worlds.reset_to_reference([0], 0, 0.0)
  controller.request(worlds, 0, "sit")
  pending = controller.status(worlds, 0)["pending"]
  assert (pending["in_steps"], pending["destination_phase"]) == (20, 0.5)
  worlds.close()
  with pytest.raises(ValueError, match="tmt_dmc.tensor.verify"):
    UnifiedController(templates, tensor, options=UnifiedOptions(selection="verified"))


def test_source_jitter_spreads_a_chunks_switches_over_each_source_cell(monkeypatch):
  seen = []

  def simulate(worlds, templates, m, source_phase, *args, **kwargs):
    seen.append(np.array(source_phase))
    zeros = np.zeros(len(m), dtype=bool)
    return transitions.Outcomes(zeros, zeros, zeros, *(np.full(len(m), np.nan),) * 4)

  monkeypatch.setattr(transitions, "simulate", simulate)
  chunk = np.array([(0, i, 1, 0, r) for i in range(4) for r in range(64)])
  settings = {"num_worlds": 256, "seed": 5, "warmup_s": 1.0, "horizon_s": 1.0, "steady": {}}
  settings.update(source_phases=np.arange(4) / 4, destination_phases=np.arange(2) / 2)
  worlds = types.SimpleNamespace(rng=None)
  population.simulate_chunk(worlds, {}, chunk, 0, dict(settings, source_jitter=False))
  population.simulate_chunk(worlds, {}, chunk, 0, dict(settings, source_jitter=True))
  population.simulate_chunk(worlds, {}, chunk, 0, dict(settings, source_jitter=True))
  grid_phase = chunk[:, 1] / 4
  np.testing.assert_array_equal(seen[0], grid_phase)
  offset = (seen[1] - grid_phase + 0.5) % 1.0 - 0.5  # cyclic
  assert np.abs(offset).max() <= 1 / 8  # within the cell: the phases that round to it
  assert np.abs(offset).min() < 0.01 and np.abs(offset).max() > 0.1  # spread over it
  np.testing.assert_array_equal(seen[1], seen[2])  # seeded by the chunk


def test_preferences_flag_is_checked():
  from tmt_dmc.tensor.quality import Preferences

  assert success.parse_preferences(None) == Preferences()
  assert success.parse_preferences(["0", "0.5", "2"]) == Preferences(0.0, 0.5, 2.0)
  for bad in (["1", "1"], ["1", "x", "1"]):
    with pytest.raises(ValueError, match="--preferences takes three weights"):
      success.parse_preferences(bad)
  with pytest.raises(ValueError, match="duration must be finite and >= 0"):
    success.parse_preferences(["-1", "0", "0"])


def test_nearest_phase_waits_for_the_grid_phase_of_the_chosen_cell(templates, tiny_tensor):
  tables = quality(tiny_tensor)
  tables.quality[:] = 0.0
  tables.quality[0, 1, 1, 1] = 1.0  # stand at phase 1/2 (cell 1 of 2) -> sit at 1/2
  worlds = SwitchingWorlds(VOCABULARY, 1, seed=0)
  # stand's 2 s cycle at 0.025 s steps: phase 0.0125 a step; from phase 0, cell 1 starts
  # at 0.25 (step 20, the first that rounds to it) and its grid phase is at step 40.
  for nearest, steps in ((False, 20), (True, 40)):
    controller = UnifiedController(
      templates, tables=tables, options=UnifiedOptions(max_wait_s=2.0, nearest_phase=nearest)
    )
    worlds.reset_to_reference([0], 0, 0.0)
    controller.request(worlds, 0, "sit")
    assert controller.status(worlds, 0)["pending"]["in_steps"] == steps, nearest
  worlds.close()


def test_simulate_takes_the_destination_directive_asked(templates):
  steady = transitions.steady_state(templates, VOCABULARY, num_worlds=4, seconds=1.0)
  worlds = SwitchingWorlds(VOCABULARY, 4, seed=0)
  asked = np.array([[0.0, 0.1], [0.0, -0.1], [0.0, 0.2], [0.0, 0.0]])
  transitions.simulate(
    worlds,
    templates,
    np.zeros(4, int),
    np.zeros(4),
    np.ones(4, int),
    np.zeros(4),
    steady,
    warmup_s=0.25,
    horizon_s=0.25,
    destination_directive=asked,
  )
  np.testing.assert_array_equal(worlds.directive, asked)
  worlds.close()


def test_speed_bins_plan_each_request_on_the_tables_of_its_speed(templates, tiny_tensor):
  from tmt_dmc import motions
  from tmt_dmc.sim.env import directive_range
  from tmt_dmc.tensor.transition_tensor import TransitionTensor

  # trot→jump: cell (1, 1) of 4×4 is good at the jump's slow speeds, (3, 3) at its fast ones.
  tensor = TransitionTensor.empty(("trot", "jump"), 4, 4, 4)
  for m, n in tensor.pairs():
    tensor.set_samples(
      m,
      n,
      np.arange(4)[:, None, None],
      np.arange(4)[None, :, None],
      np.arange(4)[None, None, :],
      alive=True,
      duration=2.0,
      effort=1.0,
      accuracy=1.0,
    )
  low, high = directive_range(motions.get("jump"))
  slow, fast = low[0] + 0.1, high[0] - 0.1
  dead = dict(alive=False, duration=np.nan, effort=np.nan, accuracy=np.nan)
  good = dict(alive=True, duration=0.0, effort=1.0, accuracy=1.0)
  tensor.set_samples("trot", "jump", 1, 1, [0, 1], speed=slow, **good)
  tensor.set_samples("trot", "jump", 1, 1, [2, 3], speed=fast, **dead)
  tensor.set_samples("trot", "jump", 3, 3, [0, 1], speed=slow, **dead)
  tensor.set_samples("trot", "jump", 3, 3, [2, 3], speed=fast, **good)
  worlds = SwitchingWorlds(("trot", "jump"), 1, seed=0)
  # The other bin's samples at weight 0.25 (speed_outside) still leave each speed its cell.
  for outside in (0.0, 0.25):
    controller = UnifiedController(
      {}, tensor, options=UnifiedOptions(speed_bins=2, speed_outside=outside, max_wait_s=2.0)
    )
    for speed, omega in ((slow, 0.25), (fast, 0.75)):
      worlds.reset_to_reference([0], 0, 0.0)
      controller.request(worlds, 0, "jump", directive=[speed, 0.0])
      assert controller.status(worlds, 0)["pending"]["destination_phase"] == omega, speed
  worlds.close()
  plain = tiny_tensor
  assert plain.speed is not None and np.isfinite(plain.speed[plain.filled]).all()  # recorded
  plain.speed = None  # as in a tensor built before speeds were recorded
  with pytest.raises(ValueError, match="records no destination speeds"):
    UnifiedController(templates, plain, options=UnifiedOptions(speed_bins=2))
