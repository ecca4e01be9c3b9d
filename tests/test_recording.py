"""Tests for references recorded from a template's own cycles (`templates.recording`)."""

import numpy as np
import pytest

from tmt_dmc import motions
from tmt_dmc.motions import clip
from tmt_dmc.sim import env as batched_env
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.templates import TemplateController, checkpoint, fidelity, recording


def test_phase_bin_means_recover_a_periodic_signal():
  rng = np.random.default_rng(0)
  phase = rng.random(20000)
  values = np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], -1)
  values += rng.normal(0.0, 0.05, values.shape)
  means = recording.phase_bin_means(phase, values, 40, smoothing=1.0)
  centres = np.arange(40) / 40
  expected = np.stack([np.sin(2 * np.pi * centres), np.cos(2 * np.pi * centres)], -1)
  # The smoothing's bias on a sine of one cycle is (1 - exp(-2 pi^2 / 40^2)): under 0.013.
  np.testing.assert_allclose(means, expected, atol=0.02)
  assert np.abs(means - expected).max() > 1e-4  # noisy samples: not an identity by accident
  unsmoothed = recording.phase_bin_means(phase, values, 40, smoothing=0.0)
  np.testing.assert_allclose(unsmoothed, expected, atol=0.03)


def test_phase_bin_means_refuse_empty_bins():
  with pytest.raises(ValueError, match="3 of 10 phase bins hold no sample"):
    recording.phase_bin_means(np.arange(7) / 10, np.zeros(7), 10)


def test_stance_schedule_closes_short_gaps_and_keeps_flights():
  share = np.zeros((40, 2))
  share[5:20, 0] = 1.0
  share[11:13, 0] = 0.2  # a 2-bin gap in a stance: closed
  share[30:40, 1] = share[0:4, 1] = 1.0  # a stance round the cycle's end
  share[1, 1] = 0.0  # a 1-bin gap in it, at the wrap
  down = recording._stance_schedule(share, shortest_gap=2)
  assert down[5:20, 0].all() and not down[:5, 0].any() and not down[20:, 0].any()
  assert down[30:, 1].all() and down[:4, 1].all() and not down[4:30, 1].any()
  # A gap longer than the shortest is a flight, kept.
  share[11:14, 0] = 0.0
  assert not recording._stance_schedule(share, shortest_gap=2)[11:14, 0].any()


def test_reference_fields_invert_the_reference_state():
  # The generator's canter: its torso pitches but never rolls or turns, so the heading
  # frame is the yaw given exactly (the recorded canter's own roll and yaw move it by 1e-5 rad).
  motion = motions.builtin("canter", generate=True)
  sim = SwitchingWorlds((motion,), 6, seed=1)
  try:
    phase = np.linspace(0.05, 0.95, 6)
    speed = np.array([1.35, 1.5, 1.8, 1.9, 2.1, 2.25])
    yaw = np.linspace(-3.0, 3.0, 6)
    qpos, qvel = batched_env.reference_qpos_qvel(
      motion, phase, yaw, sim.index, sim.model.qpos0, sim.model.nv, speed
    )
    qpos[:, sim.index.root_qpos.start : sim.index.root_qpos.start + 2] = [3.0, -2.0]
    sim.physics.set_state(sim.physics.states_from(qpos, qvel), np.arange(6))
    centres, _ = fidelity.FootPoses(sim.model, sim.character)(sim.physics.state)
    fields = recording.reference_fields(sim.physics.qpos, sim.physics.qvel, centres, sim.index)
  finally:
    sim.close()
  reference = motion.state(phase, speed)
  for key in ("joint_angles", "joint_velocities", "root_height", "root_velocity"):
    np.testing.assert_allclose(fields[key], reference[key], atol=1e-9, err_msg=key)
  np.testing.assert_allclose(
    fields["root_angular_velocity"], reference["root_angular_velocity"], atol=1e-9
  )
  sign = np.sign(np.sum(fields["root_orientation"] * reference["root_orientation"], -1))
  np.testing.assert_allclose(
    fields["root_orientation"] * sign[:, None], reference["root_orientation"], atol=1e-9
  )
  # The feet from the model's kinematics, against the reference's: within 2 mm (between
  # two strides the blend of their feet is not quite the feet of their blended joints).
  np.testing.assert_allclose(fields["foot_positions"], reference["foot_positions"], atol=2e-3)
  exact = np.isin(speed, motion.speeds)
  np.testing.assert_allclose(
    fields["foot_positions"][exact], reference["foot_positions"][exact], atol=2e-4
  )


@pytest.fixture(scope="module")
def shipped_canter():
  return TemplateController(checkpoint.load(checkpoint.shipped_path("canter")))


def _record(template, seed=0):
  return recording.record(
    template, worlds=4, seconds=1.0, warmup=0.25, seed=seed, bins=24, name="canter_test"
  )


def test_a_recorded_stride_family_runs_at_its_speeds_and_round_trips(shipped_canter, tmp_path):
  motion, figures = _record(shipped_canter)
  assert isinstance(motion, motions.StrideScaledMotion) and motion.name == "canter_test"
  np.testing.assert_allclose(motion.speeds, shipped_canter.motion.speeds)
  np.testing.assert_allclose(motion.speed_range, shipped_canter.motion.speed_range)
  assert motion.period == shipped_canter.motion.period and motion.num_samples == 24
  assert [row["alive_rate"] for row in figures] == [1.0, 1.0, 1.0]
  ran = np.array([row["mean_speed"] for row in figures])
  np.testing.assert_allclose(ran, motion.speeds, atol=0.15)  # the template tracked them
  # The canter's footfalls: every foot down once a cycle, for a third of it or more.
  summary = recording.footfall_summary(motion)
  assert all(0.25 <= duty <= 0.6 for duty in summary["duty"].values()), summary
  path = tmp_path / "canter_test.npz"
  motions.save_clip(motion, path)
  loaded = clip.load_clip(path)
  assert isinstance(loaded, motions.StrideScaledMotion)
  assert checkpoint.motion_hash(loaded) == checkpoint.motion_hash(motion)
  again, _ = _record(shipped_canter)
  assert checkpoint.motion_hash(again) == checkpoint.motion_hash(motion)  # same seed
  other, _ = _record(shipped_canter, seed=1)
  assert checkpoint.motion_hash(other) != checkpoint.motion_hash(motion)


def test_malformed_stride_families_are_refused_naming_the_file(tmp_path):
  family = motions.get("canter")
  arrays = clip.clip_arrays(family)
  assert int(arrays["format_version"]) == clip.STRIDE_FAMILY_VERSION
  bad = {**arrays, "joint_angles": arrays["joint_angles"][:2]}
  np.savez(tmp_path / "short.npz", **bad)
  with pytest.raises(ValueError, match=r"short\.npz: 'joint_angles' needs a leading axis of 3"):
    clip.load_clip(tmp_path / "short.npz")
  bad = {**arrays, "stride_speeds": arrays["stride_speeds"] + 0.1}
  np.savez(tmp_path / "speeds.npz", **bad)
  with pytest.raises(ValueError, match=r"speeds\.npz: stride 1\.450000 m/s .* is 1\.350000"):
    clip.load_clip(tmp_path / "speeds.npz")
