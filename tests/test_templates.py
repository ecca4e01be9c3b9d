"""Tests for the template controllers: networks, training loop, checkpoints, evaluation."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tmt_dmc import motions
from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig, observations
from tmt_dmc.templates import PhaseClock, TemplateController, checkpoint, networks
from tmt_dmc.templates import ppo as train
from tmt_dmc.templates import robustness as evaluate


def test_networks_shapes():
  actor, critic, normalizer = networks.make_networks(
    observations.SIZE, action_size=12, hidden=(32, 32)
  )
  td = TensorDict({"observation": torch.randn(5, observations.SIZE)}, batch_size=[5])
  out = actor(td)
  assert out["action"].shape == (5, 12)
  assert out["action"].abs().max() <= 1.0
  assert critic(td)["state_value"].shape == (5, 1)


def test_normalizer_tracks_mean_and_variance():
  normalizer = networks.ObservationNormalizer(3)
  data = torch.randn(4000, 3) * torch.tensor([1.0, 2.0, 5.0]) + torch.tensor([1.0, -2.0, 3.0])
  for chunk in data.split(1000):
    normalizer.update(chunk)
  torch.testing.assert_close(normalizer.mean.float(), data.mean(0), atol=1e-3, rtol=0)
  torch.testing.assert_close(normalizer.var.float(), data.var(0), rtol=1e-2, atol=1e-3)


def test_phase_clock():
  clock = PhaseClock(period=0.5, control_timestep=0.025, num_worlds=2)
  clock.start(0.95)
  clock.advance()
  np.testing.assert_allclose(clock.phase, [0.0, 0.0], atol=1e-12)
  with pytest.raises(ValueError, match=r"\[0, 1\)"):
    clock.start(1.0)


def test_training_is_deterministic_under_a_seed(tmp_path, tiny_ppo, tiny_run):
  first = train.train(tiny_ppo, str(tmp_path / "a"), tiny_run(512))
  second = train.train(tiny_ppo, str(tmp_path / "b"), tiny_run(512))
  for key, value in first["actor"].items():
    torch.testing.assert_close(value, second["actor"][key], rtol=0, atol=0, msg=key)
  assert first["metadata"]["samples"] == 512 == second["metadata"]["samples"]


@pytest.mark.parametrize("overlap", [False, True], ids=["sync", "overlapped"])
def test_training_improves_the_reward(tmp_path, overlap, tiny_ppo, tiny_run, logged_rewards):
  """A small learning smoke test: PPO raises the trot imitation reward within 80k frames.

  (40k frames raised it by 0.01-0.02 only, within what another CPU's rounding moves it.)
  Overlapped too: without the decoupled correction for its one-update lag, it gained 0.01."""
  config = tiny_ppo.replace(
    overlap=overlap,
    num_worlds=64,
    steps_per_batch=32,
    hidden=(64, 64),
    minibatch=512,
    epochs=4,
    learning_rate=1e-3,
    init_other_motions=0.0,
  )
  train.train(config, str(tmp_path), tiny_run(81920, checkpoint_every=100))
  rewards = logged_rewards(tmp_path)
  assert len(rewards) == 40
  assert np.mean(rewards[-4:]) > np.mean(rewards[:4]) + 0.03, rewards


def test_a_template_of_another_architecture_round_trips(tmp_path, tiny_ppo, tiny_run):
  """`hidden` and `activation` shape the networks; the checkpoint rebuilds them, and the
  controller's fast deterministic action is still the actor's own."""
  from torch import nn
  from torchrl.envs.utils import ExplorationType, set_exploration_type

  config = tiny_ppo.replace(hidden=(48, 32, 16), activation="tanh")
  template = TemplateController(train.train(config, str(tmp_path), tiny_run()))
  assert template.config.activation == "tanh" and template.config.hidden == (48, 32, 16)
  for network in (template.actor, template.critic):
    layers = [m for m in network.modules() if isinstance(m, (nn.Linear, nn.Tanh, nn.ELU))]
    assert [type(m) for m in layers[1::2]] == [nn.Tanh] * 3
    assert [m.out_features for m in layers[0:6:2]] == [48, 32, 16]
  obs = torch.as_tensor(
    np.random.default_rng(1).normal(size=(8, observations.SIZE)), dtype=torch.float32
  )
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    expected = template.actor(TensorDict({"observation": obs}, batch_size=[8]))["action"]
  np.testing.assert_array_equal(template.act(obs.numpy()), expected.numpy())
  with pytest.raises(ValueError, match="activation"):
    tiny_ppo.replace(activation="swish")


def test_fast_deterministic_action_is_the_actors_own():
  # act() skips TorchRL's TensorDict plumbing for deterministic actions: it must give
  # the ProbabilisticActor's deterministic sample exactly, on a trained template with
  # actions far from zero.
  from torchrl.envs.utils import ExplorationType, set_exploration_type

  template = TemplateController(checkpoint.load(checkpoint.shipped_path("jump")))
  obs = torch.as_tensor(
    np.random.default_rng(0).normal(size=(64, observations.SIZE)), dtype=torch.float32
  )
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    expected = template.actor(TensorDict({"observation": obs}, batch_size=[64]))["action"]
  fast = template.act(obs.numpy())
  assert np.abs(fast).max() > 0.5
  np.testing.assert_array_equal(fast, expected.numpy())


def test_checkpoint_round_trip_and_controller(tmp_path, tiny_ppo, tiny_run):
  payload = train.train(tiny_ppo, str(tmp_path), tiny_run())
  template = TemplateController(payload)
  obs = np.zeros((3, observations.SIZE), dtype=np.float32)
  assert template.act(obs).shape == (3, 12)
  assert template.act(obs[0]).shape == (12,)
  assert template.value(obs).shape == (3,)
  assert np.isfinite(template.value(obs[0]))
  # Deterministic acting is repeatable.
  np.testing.assert_array_equal(template.act(obs), template.act(obs))
  path = tmp_path / "trot.pt"
  checkpoint.save(str(path), payload)
  loaded = checkpoint.load(str(path))
  assert loaded["metadata"]["samples"] == payload["metadata"]["samples"]
  assert loaded["metadata"]["wall_hours"] > 0


def test_bad_checkpoints_are_clear_errors(tmp_path, tiny_ppo, tiny_run):
  bad = tmp_path / "bad.pt"
  bad.write_bytes(b"not a checkpoint")
  with pytest.raises(ValueError, match="not a readable template checkpoint"):
    checkpoint.load(str(bad))
  torch.save({"format": "something/else"}, bad)
  with pytest.raises(ValueError, match="expected a checkpoint of format"):
    checkpoint.load(str(bad))
  with pytest.raises(FileNotFoundError):
    checkpoint.load(str(tmp_path / "missing.pt"))
  from tmt_dmc.templates import load

  with pytest.raises(ValueError, match="trot"):
    load("gallop")
  payload = train.train(tiny_ppo, str(tmp_path / "run"), tiny_run())
  payload["metadata"]["motion_hash"] = "0" * 16
  with pytest.raises(ValueError, match="different 'trot' reference motion"):
    TemplateController(payload)


def test_motion_hash_ignores_rounding_noise_and_the_sign_of_zero():
  """The shipped clips and the generator differ in the last bits (sin and cos differ
  between CPUs), and some zero angles come out as -0.0 on one and 0.0 on the other; a
  checkpoint must load on either."""
  from tmt_dmc.motions import clip

  for name in motions.MOTIONS:
    if motions.stride_speeds(name):
      continue  # a clip holds the nominal cycle only
    generated = motions.get(name)
    shipped = clip.load_clip(clip.clip_path(name))
    assert checkpoint.motion_hash(shipped) == checkpoint.motion_hash(generated), name
  cycle = motions.get("sit")
  samples = {}
  for key, array in cycle.samples.items():
    array = np.array(array)
    if array.dtype.kind == "f":
      array[array == 0.0] = -0.0
      array[np.abs(array) < 1e-12] *= -1.0  # tiny noise around zero, of either sign
    samples[key] = array
  flipped = type(cycle)(cycle.name, cycle.period, samples)
  assert checkpoint.motion_hash(flipped) == checkpoint.motion_hash(cycle)


def test_resume_after_kill(tmp_path):
  """A run killed mid-way resumes from its last checkpoint, losing at most one interval."""
  run_dir = tmp_path / "run"
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.templates.train",
    "--motion=stand",
    f"--run_dir={run_dir}",
    "--num_worlds=16",
    "--steps_per_batch=16",
    "--total_frames=100000000",
    "--checkpoint_every=1",
    "--minibatch=128",
    "--epochs=1",
    "--push_dv=0",
  ]
  env = dict(os.environ, OMP_NUM_THREADS="1")
  process = subprocess.Popen(
    command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
  )
  checkpoint_path = run_dir / "checkpoint.pt"
  deadline = time.time() + 120
  while time.time() < deadline:
    if checkpoint_path.exists():
      state = checkpoint.load(str(checkpoint_path))
      if state["iteration"] >= 3:
        break
    time.sleep(0.5)
  os.killpg(process.pid, signal.SIGKILL)
  process.wait()
  killed_at = checkpoint.load(str(checkpoint_path))
  assert killed_at["iteration"] >= 3
  resumed_frames = killed_at["metadata"]["samples"] + 2 * 256
  result = subprocess.run(
    [
      *command[:-5],
      f"--total_frames={resumed_frames}",
      "--checkpoint_every=1",
      "--minibatch=128",
      "--epochs=1",
      "--push_dv=0",
      "--resume",
    ],
    env=env,
    capture_output=True,
    text=True,
    timeout=300,
  )
  assert result.returncode == 0, result.stderr[-2000:]
  final = checkpoint.load(str(checkpoint_path))
  assert final["metadata"]["samples"] == resumed_frames
  assert final["iteration"] == killed_at["iteration"] + 2
  assert final["metadata"]["wall_hours"] >= killed_at["metadata"]["wall_hours"]


def test_resume_with_other_settings_is_refused(tmp_path, tiny_ppo, tiny_run):
  train.train(tiny_ppo, str(tmp_path), tiny_run())
  with pytest.raises(ValueError, match=r"other settings: \['epochs'\]"):
    train.train(tiny_ppo.replace(epochs=3), str(tmp_path), tiny_run(512, resume=True))


def test_resume_on_a_changed_reference_is_refused(tmp_path, tiny_ppo, tiny_run, rehash_checkpoint):
  train.train(tiny_ppo, str(tmp_path), tiny_run())
  rehash_checkpoint(tmp_path / "checkpoint.pt")
  with pytest.raises(ValueError, match=r"another reference of its motion .*--init_from="):
    train.train(tiny_ppo, str(tmp_path), tiny_run(512, resume=True))


def test_evaluate_reports_the_figures(tmp_path, tiny_ppo, tiny_run):
  payload = train.train(tiny_ppo.replace(motion="stand"), str(tmp_path), tiny_run())
  result = evaluate.evaluate(
    TemplateController(payload),
    episodes=4,
    seconds=3.0,
    push_dv=0.5,
    push_interval=1.0,
    progress=False,
  )
  for key in ("alive_rate", "recovery_rate", "recovery_rate_every_step", "pose_error", "footfalls"):
    assert key in result
  assert 0.0 <= result["alive_rate"] <= 1.0 and 0.0 <= result["recovery_rate"] <= 1.0
  assert result["recovery_rate_every_step"] <= result["recovery_rate"]
  assert result["pushes"] == 4 * 2
  assert result["reference_footfalls"]["flight"] == 0.0
  # Every fall is counted once in the phase histogram and names at least one cause.
  falls = round(4 * (1.0 - result["alive_rate"]))
  assert sum(result["fall_phases"]) == falls
  assert (sum(result["fall_causes"].values()) >= falls) and (not result["fall_causes"]) == (
    falls == 0
  )


def test_recovery_takes_the_error_over_a_whole_cycle():
  cycle = 10
  calm = np.full(30, 0.05)
  spike = calm.copy()
  spike[3::cycle] = 0.5  # one landing step per cycle off the reference, as a jump's
  drift = np.full(30, 0.25)  # never back in the cycle
  fallen = calm.copy()
  fallen[12:] = np.inf
  recovered_late = np.concatenate([np.full(20, 0.4), np.full(10, 0.05)])
  errors = np.stack([calm, spike, drift, fallen, recovered_late], 1)
  over_cycle = evaluate.recovered_in_window(errors, cycle, 0.2)
  every_step = evaluate.recovered_in_window(errors, cycle, 0.2, every_step=True)
  # A fall after a calm cycle still shows that cycle; the caller asks the walker to survive.
  np.testing.assert_array_equal(over_cycle, [True, True, False, True, True])
  np.testing.assert_array_equal(every_step, [True, False, False, True, True])
  # The calm stretch must last a whole cycle: one calm cycle minus a step is not enough.
  short = np.concatenate([np.full(21, 0.4), np.full(9, 0.05)])[:, None]
  assert not evaluate.recovered_in_window(short, cycle, 0.2, every_step=True)[0]
  # Over a cycle, the threshold is on the RMS: just under passes, just over fails.
  assert evaluate.recovered_in_window(np.full((30, 1), 0.199), cycle, 0.2)[0]
  assert not evaluate.recovered_in_window(np.full((30, 1), 0.201), cycle, 0.2)[0]


def test_speed_error_by_directive_finds_where_a_template_lags():
  # Ten episodes: directives 1.0-2.0 m/s; the fast half runs 0.3 m/s slow, the rest on target.
  directives = np.linspace(1.0, 2.0, 10)
  offsets = np.zeros((40, 10))
  offsets[:, 5:] = -0.3
  offsets[30:, 0] = np.nan  # a fall: its windows are left out
  rows = evaluate.speed_error_by_directive(offsets, directives, window=10, bins=2)
  assert [row["episodes"] for row in rows] == [5, 5]
  assert rows[0]["directive"] == [1.0, 1.5] and rows[1]["directive"] == [1.5, 2.0]
  assert rows[0]["speed_error"] == 0.0 and rows[1]["speed_error"] == pytest.approx(0.3)
  assert rows[1]["bias"] == pytest.approx(-0.3)
  assert "alive_rate" not in rows[0]
  alive = np.arange(10) != 0  # the one that fell
  rows = evaluate.speed_error_by_directive(offsets, directives, window=10, bins=2, alive=alive)
  assert [row["alive_rate"] for row in rows] == [0.8, 1.0]


def test_contacts_by_phase_matches_the_reference_schedule(tmp_path):
  # Contacts taken from the jump's own reference reproduce its schedule, and plot.
  from tmt_dmc.templates import video

  jump = motions.get("jump")
  phases = np.random.default_rng(0).random(4000)
  by_phase = evaluate.contacts_by_phase(jump, jump.foot_contacts(phases).astype(float), phases)
  np.testing.assert_allclose(by_phase["template"], by_phase["reference"], atol=0.2)
  assert np.asarray(by_phase["reference"])[9].sum() == 0.0  # mid-flight: every foot up
  video.contacts_by_phase_plot(str(tmp_path / "jump.png"), by_phase, jump)
  assert (tmp_path / "jump.png").stat().st_size > 1000


def test_footfall_summary_recognizes_gaits():
  trot = evaluate.reference_footfalls(motions.get("trot"))
  pace = evaluate.reference_footfalls(motions.get("pace"))
  assert trot["diagonal_agreement"] > 0.95 and trot["lateral_agreement"] < 0.7
  assert pace["lateral_agreement"] > 0.95 and pace["diagonal_agreement"] < 0.7
  assert evaluate.reference_footfalls(motions.get("canter"))["flight"] > 0.1


def test_env_starts_some_episodes_in_other_motions():
  env = BatchedQuadrupedEnv(64, "stand", EnvConfig(init_other_motions=1.0), seed=0)
  env.reset()
  joints = env.physics.qpos[:, env.index.joint_qpos]
  stand = motions.get("stand").joint_angles(env.phase)
  # Every world starts away from the standing pose (in trot, canter, jump, pace or sit).
  assert np.all(np.abs(joints - stand).max(axis=1) > 0.05)
  with pytest.raises(ValueError, match="fraction"):
    BatchedQuadrupedEnv(2, "stand", EnvConfig(init_other_motions=1.5))
  env.close()


def test_training_with_worker_processes_replays_under_a_seed(tmp_path, tiny_ppo, tiny_run):
  """--backend=multiprocess: TorchRL's MultiSyncCollector, two worker processes each with
  half the worlds; the same seed gives the same weights."""

  def weights(run_dir, seed):
    payload = train.train(
      tiny_ppo.replace(num_worlds=8, steps_per_batch=8, seed=seed),
      str(run_dir),
      tiny_run(2 * 64, backend="multiprocess", collectors=2),
    )
    assert payload["metadata"]["samples"] == 2 * 64 and payload["iteration"] == 2
    return payload["actor"]

  first, again = weights(tmp_path / "a", 0), weights(tmp_path / "b", 0)
  assert all(torch.equal(first[k], again[k]) for k in first)
  with pytest.raises(ValueError, match="divide"):
    train.train(
      tiny_ppo.replace(num_worlds=9),
      str(tmp_path / "d"),
      tiny_run(128, backend="multiprocess", collectors=2),
    )


def test_unknown_backend_is_refused(tmp_path, tiny_ppo, tiny_run):
  with pytest.raises(ValueError, match="backend"):
    train.train(tiny_ppo, str(tmp_path), tiny_run(128, backend="spark"))


def test_entry_states_come_from_the_shipped_templates_rollouts():
  from tmt_dmc.templates import entry_states

  rows, hashes = entry_states.template_states(
    ["stand", "trot", "trot"], per_motion=12, num_worlds=24, num_threads=1
  )
  environment = BatchedQuadrupedEnv(1, num_threads=1)
  nq, nv = environment.model.nq, environment.model.nv
  environment.close()
  assert rows.shape == (36, nq + nv)  # a repeated motion gets its rows twice over
  assert set(hashes) == {"stand", "trot"}
  assert (
    hashes["trot"]
    == TemplateController(checkpoint.load(checkpoint.shipped_path("trot"))).content_hash
  )
  stand_rows, trot_rows = rows[:12], rows[12:]
  # Upright, after the warm-up: a trot moves (some 0.6-1.0 m/s), a stand holds still.
  assert np.all(rows[:, 2] > 0.2)
  assert np.mean(np.linalg.norm(trot_rows[:, nq : nq + 2], axis=1)) > 0.3
  assert np.mean(np.linalg.norm(stand_rows[:, nq : nq + 2], axis=1)) < 0.2
  # Rollouts of the template, not its reference: the trot has left the origin.
  assert np.mean(np.linalg.norm(trot_rows[:, 0:2], axis=1)) > 0.3
  with pytest.raises(ValueError, match="unknown source motion"):
    entry_states.template_states(["gallop"], per_motion=1)


def test_entry_states_take_a_folder_s_template_over_the_shipped_one(tmp_path):
  from tmt_dmc.templates import entry_states

  # Another trot in the folder (the shipped one's actor scaled); the stand only shipped.
  payload = checkpoint.load(checkpoint.shipped_path("trot"))
  payload["actor"] = {k: 0.5 * v for k, v in payload["actor"].items()}
  payload.pop("content_hash", None)  # other weights: save() hashes them anew
  checkpoint.save(str(tmp_path / "trot.pt"), payload)
  _, hashes = entry_states.template_states(
    ["stand", "trot"], per_motion=4, num_worlds=8, num_threads=1, templates_dir=str(tmp_path)
  )
  folder_trot = TemplateController(checkpoint.load(str(tmp_path / "trot.pt"))).content_hash
  shipped = TemplateController(checkpoint.load(checkpoint.shipped_path("trot"))).content_hash
  assert hashes["trot"] == folder_trot != shipped
  stand = TemplateController(checkpoint.load(checkpoint.shipped_path("stand"))).content_hash
  assert hashes["stand"] == stand


def test_training_from_entry_states_records_the_templates_used(tmp_path, tiny_ppo, tiny_run):
  config = tiny_ppo.replace(
    motion="jump", init_from_states=0.5, init_state_sources=("trot", "canter"), init_state_rows=8
  )
  payload = train.train(config, str(tmp_path), tiny_run())
  used = payload["metadata"]["init_state_templates"]
  assert set(used) == {"trot", "canter"}
  assert payload["config"]["init_from_states"] == 0.5


def test_steady_by_speed_reports_the_stable_test_per_speed():
  from experiments.steady_by_speed import steady_by_speed
  from tmt_dmc import templates
  from tmt_dmc.sim.env import directive_range

  trot = templates.load("trot")
  speeds = [float(directive_range(trot.motion)[0][0]), float(directive_range(trot.motion)[1][0])]
  result = steady_by_speed(trot, speeds, worlds=8, seconds=1.5, settle_s=1.0)
  assert set(result["thresholds"]) >= {"pose_error", "contact_agreement"}
  rows = result["by_speed"]
  assert [row["speed_directive"] for row in rows] == speeds
  for row in rows:
    assert 0.0 <= row["stable_rate"] <= row["alive_rate"] <= 1.0
    # The shipped trot holds its cycle across its range, unpushed.
    assert row["alive_rate"] == 1.0 and row["stable_rate"] >= 0.75
    assert 0.0 < row["worst_pose_error_per_cycle"] < result["thresholds"]["pose_error"]


def test_training_stops_at_its_time_budget(tmp_path, tiny_ppo, tiny_run):
  # A budget shorter than one iteration: the run stops after the one it cannot avoid,
  # not when the frames run out.
  payload = train.train(tiny_ppo, str(tmp_path), tiny_run(10**7, max_hours=1e-7))
  assert payload["metadata"]["samples"] == tiny_ppo.num_worlds * tiny_ppo.steps_per_batch


def test_overlapped_training_is_deterministic_and_differs_from_sync(tmp_path, tiny_ppo, tiny_run):
  # Four iterations: the third batch is the first one collected with updated weights.
  config = tiny_ppo.replace(overlap=True)
  runs = [train.train(config, str(tmp_path / n), tiny_run(1024)) for n in ("a", "b")]
  for key, value in runs[0]["actor"].items():
    torch.testing.assert_close(value, runs[1]["actor"][key], rtol=0, atol=0, msg=key)
  assert runs[0]["metadata"]["samples"] == 1024
  assert runs[0]["config"]["overlap"] is True
  sync = train.train(tiny_ppo, str(tmp_path / "s"), tiny_run(1024))
  assert any(not torch.equal(value, sync["actor"][key]) for key, value in runs[0]["actor"].items())


def test_overlapped_collection_acts_one_update_behind():
  """Batch k+1 is collected with the weights sent after the update on batch k-1."""
  policy = torch.nn.Linear(1, 1, bias=False)

  class Collector:
    def __iter__(self):
      for _ in range(5):
        yield policy.weight.item()

    def shutdown(self):
      pass

  source = torch.nn.Linear(1, 1, bias=False)
  overlapped = train.OverlappedCollection(Collector(), policy)
  seen = []
  with torch.no_grad():
    for k, weight in enumerate(overlapped, start=1):
      seen.append(weight)
      source.weight.fill_(float(k))  # "the update on batch k"
      overlapped.send_weights(source)
  overlapped.shutdown()
  initial = seen[0]
  assert seen == [initial, initial, 1.0, 2.0, 3.0]


def test_overlapped_collection_passes_on_collector_errors():
  class Broken:
    def __iter__(self):
      raise RuntimeError("physics exploded")
      yield

    def shutdown(self):
      pass

  overlapped = train.OverlappedCollection(Broken(), torch.nn.Linear(1, 1))
  with pytest.raises(RuntimeError, match="physics exploded"):
    list(overlapped)
  overlapped.shutdown()


def test_overlapped_training_refuses_an_entropy_bonus(tmp_path, tiny_ppo, tiny_run):
  with pytest.raises(ValueError, match="entropy_coef"):
    train.train(tiny_ppo.replace(overlap=True, entropy_coef=0.01), str(tmp_path), tiny_run())


def test_overlapped_collection_keeps_its_own_exploration_mode():
  """The loss sets a deterministic mode process-wide; the collection thread must not see it."""
  from tensordict.nn import InteractionType, interaction_type, set_interaction_type

  inside = threading.Event()
  release = threading.Event()

  class Collector:
    def __iter__(self):
      with set_interaction_type(InteractionType.RANDOM):  # as TorchRL's Collector does
        inside.wait(5)
        yield interaction_type()
        release.set()

    def shutdown(self):
      pass

  overlapped = train.OverlappedCollection(Collector(), torch.nn.Linear(1, 1))
  with set_interaction_type(InteractionType.DETERMINISTIC):  # as ClipPPOLoss's forward does
    inside.set()
    release.wait(5)
    (mode,) = list(overlapped)
  overlapped.shutdown()
  assert mode == InteractionType.RANDOM
