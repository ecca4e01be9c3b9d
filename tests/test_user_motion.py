"""A user's own motion, end to end through the public commands and API: a clip written
here from scratch trains a template, saved in a user folder and loaded back, and a tiny
tensor is populated between it and a built-in motion."""

import os
import subprocess
import sys

import numpy as np
import pytest

from tmt_dmc import characters, motions, templates
from tmt_dmc.tensor import population, storage
from tmt_dmc.unified import UnifiedController

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLES = 48
PERIOD = 1.2


def write_sway_clip(path):
  """A standing sway of the dog: the torso rides 2 cm up and down, the feet stay put.

  Written in the clip format by hand (`tmt_dmc.motions.clip`), from the character's leg
  geometry: no generator of the package's, no shipped clip."""
  dog = characters.get("quadruped")
  phase = np.arange(SAMPLES) / SAMPLES
  height = dog.standing_height - 0.01 + 0.01 * np.cos(2 * np.pi * phase)
  stand = dog.nominal_pose()
  feet_torso = dog.limbs.forward_kinematics(stand)  # (4, 3), torso frame
  # Feet fixed on the ground under the hips: in the torso frame they rise as it sinks.
  targets = np.repeat(feet_torso[None], SAMPLES, axis=0)
  targets[..., 2] = dog.foot_radius - height[:, None]
  angles = dog.limbs.inverse_kinematics(targets)
  step = PERIOD / SAMPLES
  velocities = (np.roll(angles, -1, 0) - np.roll(angles, 1, 0)) / (2 * step)
  vertical = (np.roll(height, -1) - np.roll(height, 1)) / (2 * step)
  feet_heading = targets.copy()
  feet_heading[..., 2] = dog.foot_radius
  np.savez(
    path,
    phase=phase,
    joint_angles=angles,
    joint_velocities=velocities,
    root_height=height,
    root_orientation=np.tile([1.0, 0.0, 0.0, 0.0], (SAMPLES, 1)),
    root_velocity=np.stack([np.zeros(SAMPLES), np.zeros(SAMPLES), vertical], -1),
    root_angular_velocity=np.zeros((SAMPLES, 3)),
    foot_positions=feet_heading,
    foot_contacts=np.ones((SAMPLES, 4), dtype=bool),
    name=np.array("sway"),
    period=np.array(PERIOD),
    format_version=np.array(2),
    character=np.array("quadruped"),
  )


def run_command(command):
  """Runs a command line of the package from the repository's root; it must succeed."""
  env = {**os.environ, "PYTHONPATH": ROOT, "OMP_NUM_THREADS": "1"}
  done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
  assert done.returncode == 0, done.stderr[-3000:]


@pytest.fixture(scope="module")
def user_templates(tmp_path_factory):
  folder = tmp_path_factory.mktemp("user")
  clip = folder / "sway.npz"
  write_sway_clip(clip)
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.templates.train",
    f"--motion={clip}",
    f"--run_dir={folder / 'run'}",
    f"--templates_dir={folder / 'templates'}",
    "--num_worlds=8",
    "--steps_per_batch=8",
    "--epochs=1",
    "--minibatch=64",
    "--total_frames=128",
    "--max_episode_steps=50",
    "--threads=1",
  ]
  run_command(command)
  yield folder
  if "sway" in motions.names():
    motions.unregister("sway")


def test_a_clip_trains_a_template_saved_in_a_user_folder(user_templates):
  saved = user_templates / "templates" / "sway.pt"
  assert saved.exists()
  assert (user_templates / "run" / "checkpoint.pt").exists()


def test_the_user_template_loads_back_with_its_motion_from_the_checkpoint(user_templates):
  if "sway" in motions.names():
    motions.unregister("sway")  # a fresh process: only the checkpoint knows the motion
  template = templates.load("sway", path=user_templates / "templates")
  assert template.name == "sway" and "sway" in motions.names()
  assert template.character is characters.get("quadruped")
  motion = motions.get("sway")
  np.testing.assert_allclose(motion.period, PERIOD)
  # The same clip from the file: the motion the template carries is the user's, exactly.
  from_file = motions.load_clip(user_templates / "sway.npz")
  np.testing.assert_array_equal(motion.samples["joint_angles"], from_file.samples["joint_angles"])
  action = template.act(np.zeros((3, template.config.observation_size), dtype=np.float32))
  assert action.shape == (3, 12) and np.all(np.abs(action) <= 1.0)


def test_a_missing_user_template_names_the_folder_and_what_it_holds(user_templates):
  with pytest.raises(FileNotFoundError, match=r"no template 'bound' in .*sway\.pt"):
    templates.load("bound", path=user_templates / "templates")


def test_a_tiny_tensor_joins_the_user_motion_and_a_builtin(user_templates, tiny_population):
  loaded = templates.load_all(("stand", "sway"), user_templates / "templates")
  assert loaded["stand"].path.endswith(os.path.join("checkpoints", "stand.pt"))
  path = user_templates / "stand_sway.npz"
  tensor = population.populate(loaded, ("stand", "sway"), tiny_population, path=path)
  assert tensor.vocabulary == ("stand", "sway")
  assert tensor.metadata["character"] == "quadruped"
  assert tensor.fill_fraction() == 1.0
  reloaded = storage.load_for(loaded, path)
  controller = UnifiedController(loaded, reloaded)
  assert set(controller.templates) == {"stand", "sway"}


def test_tensor_build_takes_a_clip_path_and_the_user_folder(user_templates):
  out = user_templates / "built.npz"
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.tensor.build",
    f"--vocab=stand,{user_templates / 'sway.npz'}",
    f"--templates_dir={user_templates / 'templates'}",
    f"--out={out}",
    "--cells=2",
    "--repetitions=1",
    "--num_worlds=4",
    "--warmup_s=0.25",
    "--horizon_s=1.0",
  ]
  run_command(command)
  assert storage.load(out).vocabulary == ("stand", "sway")
