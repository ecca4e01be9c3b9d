"""The viewer's session driven headless through dm_control's viewer runtime (no window), and,
where `xvfb-run` exists, the viewer opened under Xvfb for a screenshot."""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from dm_control.viewer import runtime

from tmt_dmc.viewer import Session

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class RecordingPlanner:
  def __init__(self):
    self.steps = 0
    self.resets = 0

  def reset(self):
    self.resets += 1

  def step(self, physics):
    self.steps += 1


@pytest.fixture(scope="module")
def session():
  return Session("hole_jump", planner=False)


def keys_of(session):
  return {label.split(":")[0]: action for _, action, label in session.bindings()}


def rows(session):
  return dict(session.get_columns())


def test_keys_request_switches_and_the_overlay_follows(session):
  viewer_runtime = runtime.Runtime(session.env, session)
  viewer_runtime.tick(0.0, False)  # the first episode starts
  for _ in range(8):
    viewer_runtime.tick(session.runner.control_timestep, False)
  assert session.env.physics.data.time > 0.1
  assert rows(session)["Motion"].startswith("trot") and rows(session)["Pending"] == "none"
  keys = keys_of(session)
  assert set(keys) == {"1", "2", "3", "W", "S", "A", "D", "P"}
  speed = float(session.runner.directive[0, 0])
  keys["W"]()
  assert session.runner.directive[0, 0] == pytest.approx(speed + 0.1)
  keys["A"]()
  assert session.runner.directive[0, 1] == pytest.approx(0.1)
  keys["2"]()
  assert rows(session)["Pending"].startswith("canter in ")
  assert "phi* " in rows(session)["Pending"] and "omega* " in rows(session)["Pending"]
  for _ in range(100):
    viewer_runtime.tick(session.runner.control_timestep, False)
    if session.env.task.motion.name == "canter":
      break
  assert viewer_runtime.state == runtime.State.RUNNING
  assert rows(session)["Motion"].startswith("canter")
  assert rows(session)["Last switch"].startswith("trot->canter")
  assert rows(session)["Pending"] == "none"
  keys["3"]()
  assert rows(session)["Pending"].startswith("jump in ")
  session.reset()  # a restart drops it
  assert rows(session)["Pending"] == "none" and rows(session)[""] == "restarted"


def test_a_key_before_the_first_step_counts():
  session = Session("hole_jump", planner=False)
  viewer_runtime = runtime.Runtime(session.env, session)
  viewer_runtime.tick(0.0, False)  # reset, no step yet
  keys_of(session)["2"]()
  for _ in range(100):
    viewer_runtime.tick(session.runner.control_timestep, False)
    if session.env.task.motion.name == "canter":
      break
  assert rows(session)["Last switch"].startswith("trot->canter")


def test_the_planner_key(session):
  real = session.planner
  session.planner = RecordingPlanner()
  try:
    keys = keys_of(session)
    keys["P"]()
    assert session.planner_on and session.planner.resets == 1
    action = session(session.env.step(np.zeros(12)))
    assert action.shape == (12,) and session.planner.steps == 1
    keys["3"]()  # a key request takes over from the planner
    assert not session.planner_on and rows(session)["Planner"] == "off"
    session(session.env.step(np.zeros(12)))
    assert session.planner.steps == 1
  finally:
    session.planner = real


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
def test_the_viewer_opens_under_xvfb(tmp_path):
  screenshot = tmp_path / "viewer.png"
  command = [
    "xvfb-run",
    "-a",
    "-s",
    "-screen 0 1024x768x24",
    sys.executable,
    "-m",
    "tmt_dmc.viewer",
    "--task=hole_jump",
    "--planner=false",
    f"--screenshot={screenshot}",
    "--frames=15",
    "--width=640",
    "--height=480",
  ]
  env = dict(os.environ, MUJOCO_GL="glfw")
  done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
  assert done.returncode == 0, done.stderr[-2000:]
  from PIL import Image

  image = np.asarray(Image.open(screenshot))
  assert image.shape[:2] == (480, 640)
  assert image.std() > 10  # a scene, not a blank frame


def test_an_imitation_task_needs_no_tensor():
  session = Session("imitation_canter")
  assert session.planner is None and rows(session)["Planner"] == "none"
  keys_of(session)["P"]()
  assert rows(session)[""] == "imitation_canter has no planner"
  action = session(session.env.reset())
  assert action.shape == (12,) and rows(session)["Motion"].startswith("canter")
