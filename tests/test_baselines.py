"""Tests for the Table 1 baselines: interfaces, the gate's mixture, the stitched clip, PPO."""

import os
import re
import types

import numpy as np
import pytest
import torch
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from tmt_dmc import motions, templates
from tmt_dmc.baselines import common, gating, motion_imitation, tmt, value_function
from tmt_dmc.sim import observations
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import storage

VOCABULARY = ("trot", "canter", "jump")
TINY = {"num_worlds": 8, "steps_per_batch": 8, "minibatch": 64, "hidden": [16, 16]}


@pytest.fixture(scope="module")
def loaded():
  torch.set_num_threads(1)
  return {m: templates.load(m) for m in VOCABULARY}


def untrained_payload(config, make_networks):
  """A checkpoint payload of freshly initialized networks (seeded like training)."""
  torch.manual_seed(config["seed"])
  actor, critic, _ = make_networks(config)
  return {"config": config, "actor": actor.state_dict(), "critic": critic.state_dict()}


def make_controllers(loaded):
  imitation_config = motion_imitation.default_config(VOCABULARY, **TINY)
  gating_config = gating.default_config(loaded, VOCABULARY, **TINY)
  return {
    "imitation": motion_imitation.controller(
      untrained_payload(imitation_config, motion_imitation.make_networks)
    ),
    "gating": gating.controller(untrained_payload(gating_config, gating.make_networks), loaded),
    "value_function": value_function.controller(loaded, VOCABULARY)[0],
    "tmt": tmt.controller(loaded, VOCABULARY)[0],
  }


def test_every_baseline_drives_switching_worlds(loaded):
  """The UnifiedController interface: act gives (N, 12) residuals; a request is honoured."""
  worlds = SwitchingWorlds(VOCABULARY, 3, seed=0)
  for name, controller in make_controllers(loaded).items():
    assert isinstance(controller.pending, dict) and hasattr(controller, "rng"), name
    assert isinstance(controller.templates, dict), name
    worlds.reset_to_reference([0, 1, 2], 0, [0.1, 0.5, 0.9])
    action = controller.act(worlds)
    assert action.shape == (3, 12) and np.all(np.isfinite(action)), name
    worlds.step(action)
    controller.request(worlds, [0, 1, 2], "canter")
    # Every strategy hands the world to the destination within 2 s (TMT and the value
    # function wait at most max_wait_s; imitation waits for the end of the trot cycle).
    for _ in range(int(2.5 / worlds.control_timestep)):
      worlds.step(controller.act(worlds))
    assert [worlds.names[a] for a in worlds.active] == ["canter"] * 3, name
    assert not controller.pending, name
    with pytest.raises(ValueError, match="unknown motion"):
      controller.request(worlds, [0], "gallop")
  worlds.close()


def test_gate_weights_sum_to_one_and_a_one_hot_gate_plays_that_template(loaded):
  config = gating.default_config(loaded, VOCABULARY, **TINY)
  actor, _, _ = gating.make_networks(config)
  core = gating.ExpertMix(loaded, VOCABULARY)
  worlds = SwitchingWorlds(VOCABULARY, 4, seed=1)
  worlds.reset_to_reference(np.arange(4), [0, 1, 2, 0], [0.2, 0.4, 0.6, 0.8], noise=0.02)
  core.reset(worlds, np.arange(4))
  observed = core.observe(worlds)
  assert observed["observation"].shape == (4, observations.SIZE + 3)
  assert observed["expert_targets"].shape == (4, 3, 12)
  gate = next(m for m in actor.modules() if isinstance(m, gating.GateMix))
  with torch.no_grad():
    weights = gate.weights(torch.from_numpy(observed["observation"]))
  torch.testing.assert_close(weights.sum(-1), torch.ones(4))
  assert torch.all(weights > 0)
  targets = torch.from_numpy(observed["expert_targets"])
  base = worlds.observe()
  reference = worlds.reference_joint_angles()
  scale = worlds.action_scale
  for k, name in enumerate(VOCABULARY):
    one_hot = torch.zeros(4, 3)
    one_hot[:, k] = 1.0
    mixed = gating.mix(one_hot, targets).numpy()
    active = worlds.active == k
    # The active template: its action on the world's own observation, bit for bit.
    np.testing.assert_array_equal(mixed[active], loaded[name].act(base)[active])
    # Another template: its own absolute joint targets at its own phase and directive.
    rows = base.copy()
    angle = 2 * np.pi * core.clocks[:, k]
    rows[:, observations.SLICES["phase"]] = np.stack([np.sin(angle), np.cos(angle)], -1)
    rows[:, observations.SLICES["directive"]] = common.nominal_directive(motions.get(name))
    own = motions.get(name).joint_angles(core.clocks[:, k]) + scale * loaded[name].act(rows)
    np.testing.assert_allclose(
      (reference + scale * mixed)[~active], own[~active], rtol=0, atol=1e-5
    )
  # Through the whole controller: a saturated gate (one-hot in float32) plays the
  # requested template exactly.
  saturated = gating.default_config(loaded, VOCABULARY, gate_prior=1e4, **TINY)
  controller = gating.controller(untrained_payload(saturated, gating.make_networks), loaded)
  action = controller.act(worlds)
  expected = np.zeros((4, 12))
  for k, name in enumerate(VOCABULARY):
    chosen = worlds.active == k
    expected[chosen] = loaded[name].act(base)[chosen]
  np.testing.assert_array_equal(action, expected)
  worlds.close()


def _play_transition(fade_s, speed=1.8):
  """Trot worlds asked for canter at `speed`; the stitched reference and labels step by
  step."""
  worlds = SwitchingWorlds(VOCABULARY, 2, seed=0)
  core = motion_imitation.StitchedReference(VOCABULARY, fade_s=fade_s)
  worlds.reset_to_reference([0, 1], 0, [0.3, 0.7])
  core.reset(worlds, [0, 1])
  core.request(worlds, [0, 1], 1, np.array([[speed, 0.0], [speed, 0.0]]))
  rows = []
  for _ in range(60):
    reference = core.reference()
    rows.append(
      {
        "joints": reference["joint_angles"],
        "velocities": reference["joint_velocities"],
        "label": worlds.active.copy(),
        "phase": worlds.phase.copy(),
        "fading": core.fading().copy(),
        "motion": core.motion.copy(),
        "reference_phase": core.phase.copy(),
      }
    )
    result = worlds.step(core.world_action(worlds, np.zeros((2, 12))))
    core.after_step(worlds, [0, 1])
    rows[-1]["reward"] = core.reward(worlds, result)
    rows[-1]["world_reward"] = result["reward"]
    rows[-1]["fading_after"] = core.fading().copy()
  worlds.close()
  return rows


def test_stitched_reference_cross_fades_and_matches_each_motion_away_from_seams():
  trot, canter = motions.get("trot"), motions.get("canter")
  rows = _play_transition(motion_imitation.FADE_S)
  joints = np.stack([r["joints"] for r in rows])  # (T, 2, 12)
  fading = np.stack([r["fading"] for r in rows])
  labels = np.stack([r["label"] for r in rows])
  assert fading.any(axis=0).all(), "both worlds must cross a seam"
  for world in range(2):
    steps = np.flatnonzero(fading[:, world])
    first, last = steps[0], steps[-1]
    # Seamless: it starts at the end of a trot cycle, lasts fade_s and moves the label halfway.
    assert rows[first - 1]["reference_phase"][world] > 0.9
    assert len(steps) == round(motion_imitation.FADE_S / 0.025)
    label_moves = np.flatnonzero(np.diff(labels[:, world]))
    assert len(label_moves) == 1 and first < label_moves[0] + 1 <= last
    for t, row in enumerate(rows):
      if t < first:  # the trot's reference, exactly
        np.testing.assert_allclose(joints[t, world], trot.joint_angles(row["phase"][world]))
        assert row["label"][world] == 0
      elif t > last:  # the canter's, exactly, and the world is labelled canter
        np.testing.assert_allclose(joints[t, world], canter.joint_angles(row["phase"][world]))
        assert row["label"][world] == 1
      if not row["fading"][world] and not row["fading_after"][world]:
        # Away from seams the reward is the templates' imitation reward.
        np.testing.assert_allclose(row["reward"][world], row["world_reward"][world], atol=1e-9)
  # Continuous: beyond what the references' own joint velocities explain, no step of the
  # cross-fade jumps by more than a third of the seam's gap; a hard cut (no fade) jumps
  # by all of it.
  assert unexplained_jump(rows) < unexplained_jump(_play_transition(1e-9)) / 3
  assert unexplained_jump(_play_transition(1e-9)) > 0.5


def test_stitched_reference_follows_the_stride_of_the_directive_s_speed():
  # The canter's strides are recorded at each speed, not scaled copies of one: at the top
  # of its range the reference (and so the reward) is that speed's stride, as the
  # templates' is.
  canter = motions.get("canter")
  rows = _play_transition(motion_imitation.FADE_S, speed=2.25)
  fading = np.stack([r["fading"] for r in rows])
  for world in range(2):
    last = np.flatnonzero(fading[:, world])[-1]
    for row in rows[last + 1 :]:
      phase = np.array([row["phase"][world]])
      np.testing.assert_allclose(row["joints"][world], canter.joint_angles(phase, 2.25)[0])
      if not row["fading_after"][world]:
        np.testing.assert_allclose(row["reward"][world], row["world_reward"][world], atol=1e-9)
  assert np.abs(canter.joint_angles(phase, 2.25) - canter.joint_angles(phase)).max() > 0.01


def unexplained_jump(rows):
  """Largest per-step joint change not explained by the reference velocities (rad)."""
  joints = np.stack([r["joints"] for r in rows])
  velocities = np.stack([r["velocities"] for r in rows])
  predicted = 0.5 * (velocities[1:] + velocities[:-1]) * 0.025
  return float(np.abs(np.diff(joints, axis=0) - predicted).max())


def test_training_envs_meet_torchrl_specs(loaded):
  for core, config in (
    (motion_imitation.make_core(motion_imitation.default_config(VOCABULARY)), TINY),
    (gating.ExpertMix(loaded, VOCABULARY), TINY),
  ):
    env = common.RequestEnv(core, VOCABULARY, {**common.PPO_DEFAULTS, **config}, 4, seed=0)
    check_env_specs(env)
    env.close()


def _deterministic_return(config, actor, steps=150, worlds=64):
  """Mean reward until the first fall, deterministic policy, fixed starts and requests."""
  env = common.RequestEnv(
    motion_imitation.make_core(config), config["vocabulary"], config, worlds, seed=123
  )
  with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
    rollout = env.rollout(steps, actor, break_when_any_done=False)
  env.close()
  reward = rollout["next", "reward"][..., 0]
  done = rollout["next", "done"][..., 0].float()
  alive = torch.cat([torch.ones(worlds, 1), torch.cumprod(1 - done, dim=1)[:, :-1]], dim=1)
  return float((reward * alive).sum(1).mean())


def test_imitation_ppo_improves_the_return(tmp_path):
  """Learning smoke test: 20k samples of PPO lengthen the imitation policy's return."""
  settings = {
    "num_worlds": 64,
    "steps_per_batch": 32,
    "hidden": [64, 64],
    "minibatch": 512,
    "learning_rate": 1e-3,
  }
  vocabulary = ("trot", "canter")
  config = motion_imitation.default_config(vocabulary, **settings)
  torch.manual_seed(config["seed"])  # the very initialization training starts from
  before, _, _ = motion_imitation.make_networks(config)
  payload = motion_imitation.train(
    vocabulary, str(tmp_path), budget_hours=1.0, budget_frames=20480, progress=False, **settings
  )
  assert payload["metadata"]["samples"] == 20480 and payload["metadata"]["wall_hours"] > 0
  after, _, _ = motion_imitation.make_networks(config)
  after.load_state_dict(payload["actor"])
  initial, trained = _deterministic_return(config, before), _deterministic_return(config, after)
  assert trained > initial + 10.0, (initial, trained)
  # The budget is spent: a second call reuses the checkpoint instead of training more.
  again = motion_imitation.train(
    vocabulary, str(tmp_path), budget_hours=1.0, budget_frames=20480, progress=False, **settings
  )
  assert again["metadata"] == payload["metadata"]
  with pytest.raises(ValueError, match="other settings"):
    motion_imitation.train(
      vocabulary, str(tmp_path), budget_hours=1.0, progress=False, **{**settings, "epochs": 2}
    )


def test_costs_come_from_the_checkpoints_and_the_tensors(loaded):
  _, value_cost = value_function.controller(loaded, ("trot", "canter"))
  expected = loaded["trot"].metadata["wall_hours"] + loaded["canter"].metadata["wall_hours"]
  assert value_cost["hours"] == pytest.approx(expected)
  _, tmt_cost = tmt.controller(loaded, ("trot", "canter"))
  # The T+C tensor records its population time in its metadata.
  tensor = storage.load(storage.default_path(("trot", "canter")))
  assert tmt_cost["breakdown"]["population_source"] == "tensor metadata['population_wall_s']"
  seconds = tensor.metadata["population_wall_s"]
  assert tmt_cost["population_hours"] == pytest.approx(seconds / 3600) and seconds > 60
  # A tensor without it (built before it was recorded): the build log's summary JSON.
  hours, source = tmt.population_hours(
    types.SimpleNamespace(metadata={}), storage.default_path(("trot", "canter"))
  )
  assert source == os.path.join("benchmarks", "results", "tensor_tc", "build.txt")
  text = open(os.path.join(tmt.REPOSITORY, source)).read()
  logged = float(re.search(r'"wall_s_this_run": ([0-9.]+)', text).group(1))
  assert hours == pytest.approx(logged / 3600)
  assert tmt_cost["hours"] == pytest.approx(expected)
  with pytest.raises(FileNotFoundError, match="tensor.build"):
    tmt.controller(loaded, ("trot", "jump"))
  with pytest.raises(ValueError, match="unknown motions"):
    value_function.controller(loaded, ("trot", "gallop"))


def test_the_four_strategies_see_identical_trials(loaded, monkeypatch):
  """evaluate_pairs hands every strategy the same trials: the same starting states, and the
  same destination directives drawn at the same step (the protocol has no pushes), so a
  difference in success is the strategies' own."""
  from tmt_dmc.tensor import success

  class RecordingWorlds(SwitchingWorlds):
    steps_taken = 0

    def reset_to_reference(self, worlds, motion_ids, phases, directive=None, noise=0.0):
      super().reset_to_reference(worlds, motion_ids, phases, directive, noise)
      record["starts"].append(np.hstack([self.physics.get_state(), self.phase[:, None]]))

    def random_directive(self, motion_ids):
      drawn = super().random_directive(motion_ids)
      step = np.full((len(drawn), 1), self.steps_taken)
      record["directives"].append(np.hstack([step, np.asarray(motion_ids)[:, None], drawn]))
      return drawn

    def step(self, actions, *args, **kwargs):
      self.steps_taken += 1
      return super().step(actions, *args, **kwargs)

    def close(self):
      pass  # one set of worlds for the four runs (each starts by resetting every world)

  shared = RecordingWorlds(VOCABULARY, 4, seed=0)

  def fresh_run(vocabulary, num_worlds, num_threads=None, seed=0):
    shared.steps_taken = 0
    return shared

  monkeypatch.setattr(success, "SwitchingWorlds", fresh_run)
  thresholds = {"pose_error": 0.2, "contact_agreement": 0.75, "effort_per_cycle": 1.0}
  seen = {}
  for name, controller in make_controllers(loaded).items():
    record = {"starts": [], "directives": []}
    success.evaluate_pairs(
      controller,
      VOCABULARY,
      trials=2,
      num_worlds=4,
      pairs=[("trot", "jump"), ("jump", "canter")],
      warmup_s=0.1,
      settle_s=0.05,
      hold_s=0.05,
      steady=dict.fromkeys(VOCABULARY, thresholds),
      progress=False,
    )
    seen[name] = {key: np.vstack(rows) for key, rows in record.items()}
  SwitchingWorlds.close(shared)
  reference = seen.pop("tmt")
  assert reference["starts"].shape[0] == 4  # one batch of four worlds
  # Every world draws a directive at its start (step 0) and one at its request.
  steps = reference["directives"][:, 0]
  assert (steps == 0).sum() == 4 and (steps > 0).sum() == 4 and len(set(steps[steps > 0])) == 1
  for name, record in seen.items():
    for key, rows in record.items():
      np.testing.assert_array_equal(rows, reference[key], err_msg=f"{name}: {key}")
