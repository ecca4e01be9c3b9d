"""A user's own motion, end to end through the public commands and API, as
docs/your_own_motion.md walks it: a clip written by the example's own generator
(`examples/bound_clip.py`), a template trained on it and saved in a user folder, loaded
back, a tensor grown by it (`tensor.build --extend`), and the unified controller over
them in a task (`examples/bound_task.py`), all at tiny sizes."""

import ast
import os
import subprocess
import sys

import numpy as np
import pytest

from examples import bound_clip, bound_task
from tmt_dmc import characters, motions, templates
from tmt_dmc.tensor import growth, storage
from tmt_dmc.tensor.transition_tensor import TransitionTensor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")


def run_command(command):
  """Runs a command line of the package from the repository's root; it must succeed."""
  env = {**os.environ, "PYTHONPATH": ROOT, "OMP_NUM_THREADS": "1"}
  done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
  assert done.returncode == 0, done.stderr[-3000:]


@pytest.fixture(scope="module")
def user_templates(tmp_path_factory):
  folder = tmp_path_factory.mktemp("user")
  clip = folder / "bound.npz"
  bound_clip.write_bound_clip(clip)  # what `python -m examples.bound_clip --out=...` writes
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
  if "bound" in motions.names():
    motions.unregister("bound")


def test_the_examples_use_the_public_api_only():
  # The clip's script: the character's geometry and the motions' clip format and registry.
  public = {"characters": characters.__all__, "motions": motions.__all__}
  tree = ast.parse(open(os.path.join(EXAMPLES, "bound_clip.py")).read())
  imported = [node for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)]
  ours = [node for node in imported if node.module.startswith("tmt_dmc")]
  assert [(n.module, [a.name for a in n.names]) for n in ours] == [
    ("tmt_dmc", ["characters", "motions"])
  ]
  used = {
    (node.value.id, node.attr)
    for node in ast.walk(tree)
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
  }
  assert all(attr in public[module] for module, attr in used if module in public), used
  # The task's script: the package's modules, none of their private names.
  tree = ast.parse(open(os.path.join(EXAMPLES, "bound_task.py")).read())
  names = [a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names]
  assert not [name for name in names if name.startswith("_")]
  assert not [
    node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute) and node.attr[0] == "_"
  ]


def test_a_clip_trains_a_template_saved_in_a_user_folder(user_templates):
  saved = user_templates / "templates" / "bound.pt"
  assert saved.exists()
  assert (user_templates / "run" / "checkpoint.pt").exists()


def test_the_user_template_loads_back_with_its_motion_from_the_checkpoint(user_templates):
  if "bound" in motions.names():
    motions.unregister("bound")  # a fresh process: only the checkpoint knows the motion
  template = templates.load("bound", path=user_templates / "templates")
  assert template.name == "bound" and "bound" in motions.names()
  assert template.character is characters.get("quadruped")
  motion = motions.get("bound")
  # The same clip from the file: the motion the template carries is the user's, exactly.
  from_file = motions.load_clip(user_templates / "bound.npz")
  np.testing.assert_array_equal(motion.samples["joint_angles"], from_file.samples["joint_angles"])
  contacts = motion.foot_contacts(np.arange(400) / 400)  # fore pair together, hind together
  np.testing.assert_array_equal(contacts[:, 0], contacts[:, 1])
  np.testing.assert_array_equal(contacts[:, 2], contacts[:, 3])
  assert np.any(contacts[:, 0] != contacts[:, 2]) and not contacts.any(axis=1).all()
  action = template.act(np.zeros((3, template.config.observation_size), dtype=np.float32))
  assert action.shape == (3, 12) and np.all(np.abs(action) <= 1.0)


def test_a_missing_user_template_names_the_folder_and_what_it_holds(user_templates):
  with pytest.raises(FileNotFoundError, match=r"no template 'gallop' in .*bound\.pt"):
    templates.load("gallop", path=user_templates / "templates")


def planted_base(path):
  """A trot and stand tensor to grow, of the shipped one's protocol and steady states at a
  2 x 2 grid, one sample a cell, 16 worlds a chunk (its own samples are not needed)."""
  shipped = storage.select(storage.load(storage.default_path(bound_task.VOCABULARY[:4])), OLD)
  metadata = dict(shipped.metadata, num_worlds=16, warmup_s=0.25, horizon_s=1.0)
  storage.save(TransitionTensor.empty(OLD, 2, 2, 1, metadata=metadata), path)
  return storage.load(path)


OLD = ("trot", "stand")


def test_the_user_motion_grows_a_tensor_and_plays_a_task(user_templates):
  base = planted_base(user_templates / "base.npz")
  grown_path = user_templates / "grown.npz"
  command = [
    sys.executable,
    "-m",
    "tmt_dmc.tensor.build",
    f"--extend={user_templates / 'base.npz'}",
    f"--add={user_templates / 'bound.npz'}",
    f"--templates_dir={user_templates / 'templates'}",
    f"--out={grown_path}",
  ]
  run_command(command)
  grown = storage.load(grown_path)
  assert grown.vocabulary == ("trot", "stand", "bound")
  step = grown.metadata[growth.GROWTH][-1]
  assert step["added"] == ["bound"] and step["pairs"] == 4
  assert grown.filled.sum() == 4 * 2 * 2  # the four new pairs, nothing else
  assert storage.select(grown, OLD).fingerprint() == base.fingerprint()
  # The controller over the shipped templates and the user's, in the user's order.
  unified = bound_task.controller(
    ("bound", "trot", "stand"), user_templates / "templates", grown_path
  )
  assert unified.templates["stand"].path.endswith(os.path.join("checkpoints", "stand.pt"))
  assert unified.tensor.vocabulary == grown.vocabulary  # looked up by name
  metrics = bound_task.episode(unified, seed=0, time_limit=0.5)
  assert metrics["success"] is False and metrics["time_s"] == pytest.approx(0.5, abs=0.05)
