"""The README's main job, at a tiny size: it writes a contact sheet and a video."""

import functools
import os

import imageio.v2 as imageio
import numpy as np
import pytest
from absl.testing import flagsaver

from tmt_dmc import demo

needs_gl = pytest.mark.skipif(
  not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"),
  reason="rendering needs MUJOCO_GL=osmesa (Debian's libosmesa6) or a display",
)


@needs_gl
def test_demo_writes_contact_sheet_and_video(tmp_path):
  from absl import flags

  flags.FLAGS.mark_as_parsed()
  with flagsaver.flagsaver(
    task="motions",
    out=str(tmp_path),
    play=["trot", "sit"],
    key_poses=3,
    cycles=1,
    width=96,
    height=64,
  ):
    demo.main([])
  sheet = imageio.imread(tmp_path / "motions.png")
  assert sheet.shape[:2] == (2 * 64, 3 * 96)
  # Not a blank picture: the walker and floor make the pixels vary.
  assert np.std(sheet[..., :3]) > 10
  frames = imageio.mimread(tmp_path / "motions.mp4", memtest=False)
  expected = round(0.48 * 30) + round(2.0 * 30)
  assert len(frames) == expected
  assert not list(tmp_path.glob("*.tmp*"))


def test_demo_fails_clearly_without_gl(monkeypatch):
  monkeypatch.delenv("MUJOCO_GL", raising=False)
  monkeypatch.delenv("DISPLAY", raising=False)
  with pytest.raises(RuntimeError, match="MUJOCO_GL=osmesa"):
    demo.MotionPlayer(32, 32, "walker/side")


@needs_gl
def test_demo_runs_the_hole_jump_task(tmp_path, monkeypatch):
  """The README's main job: the task episode, its video, timeline and JSON outcome."""
  import json

  from absl import flags

  flags.FLAGS.mark_as_parsed()
  out = tmp_path / "outcome.json"
  # The planner measures each footprint with 512 worlds (26 s each here); the demo's
  # pipeline is what this test is about, and 64 worlds plan a 0.2 m hole as well.
  from tmt_dmc.tasks.planners import hole_jump

  monkeypatch.setattr(
    hole_jump, "footprint_of", functools.partial(hole_jump.footprint_of, worlds=64)
  )
  with flagsaver.flagsaver(
    task="hole_jump",
    hole_width=0.2,
    out=str(tmp_path),
    json_out=str(out),
    width=64,
    height=48,
    fps=20,
    camera="walker/back",
    cache_dir=str(tmp_path / "cache"),
  ):
    demo.main([])
  outcome = json.loads(out.read_text())
  # The planner's jump footprints are kept, one file each (run speeds of the plan it took).
  assert len(list((tmp_path / "cache").glob("jump_footprint_*.npz"))) == 3
  assert set(outcome) >= {"success", "time_s", "transitions", "video", "timeline"}
  assert outcome["success"] is True  # past the goal line without a fall
  # The planner asked for the run, then the jump: the transitions say so, in order.
  motions = [t[2] for t in outcome["transitions"]]
  assert motions[:2] == ["canter", "jump"]
  # A 0.2 m hole takes the first plan: the jump's first flight at its nominal speed.
  assert outcome["plans"] == [{"jump_speed": 2.4, "flight": 1, "run_speed": None}]
  # --fps: a frame every 1/20 s of the episode, from the first step on.
  frames = imageio.mimread(outcome["video"], memtest=False)
  assert len(frames) == int(outcome["time_s"] * 20 + 1e-9) + 1
  assert imageio.imread(outcome["timeline"]).std() > 10


@needs_gl
def test_demo_refuses_an_unknown_camera_before_the_episode(tmp_path):
  from absl import app, flags

  flags.FLAGS.mark_as_parsed()
  out, cache = tmp_path / "out", tmp_path / "cache"
  with flagsaver.flagsaver(
    task="hole_jump", out=str(out), cache_dir=str(cache), camera="walker/front"
  ):
    with pytest.raises(app.UsageError, match="no camera 'walker/front'.*top_camera"):
      demo.main([])
  assert not list(out.iterdir()) and not list(cache.iterdir())


def test_demo_takes_a_character():
  """--character: the task's vocabulary becomes that character's motions; one without
  shipped templates, or an unknown character, is refused before any work."""
  from absl import app, flags

  from tmt_dmc.tasks import episodes

  entry = episodes.planned_task("goal_reach")
  assert demo.task_vocabulary(entry) == entry.vocabulary
  assert demo.task_vocabulary(entry, "quadruped") == entry.vocabulary
  biped = demo.task_vocabulary(entry, "biped")
  assert set(biped) == {"biped_walk", "biped_jog", "biped_run", "biped_stand"}
  flags.FLAGS.mark_as_parsed()
  with flagsaver.flagsaver(task="motions", character="biped"):
    assert demo.played_motions() == biped
  with flagsaver.flagsaver(task="motions", character="biped", play=["biped_stand"]):
    assert list(demo.played_motions()) == ["biped_stand"]
  with flagsaver.flagsaver(task="motions", character="robot"):
    with pytest.raises(
      app.UsageError, match="unknown character 'robot'; registered: .*biped.*quadruped"
    ):
      demo.check_flags()
  with flagsaver.flagsaver(task="goal_reach", character="biped"):
    with pytest.raises(app.UsageError, match="no shipped template of biped_walk.*--controller"):
      demo.check_flags()
