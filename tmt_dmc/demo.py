"""The README's main job: play every motion of the vocabulary on the walker.

    MUJOCO_GL=osmesa python -m tmt_dmc.demo --out=out/demo

Writes `motions.png`, a contact sheet of each motion's key poses (one row a motion,
one column a phase), and `motions.mp4`, two cycles of each motion played on the walker
with its reference root motion, and prints what it wrote.
"""

import json
import os

import numpy as np
from absl import app, flags
from tqdm import tqdm

from tmt_dmc import motions, render
from tmt_dmc.sim import env as batched_env
from tmt_dmc.sim.physics import ModelIndex, build_model

FLAGS = flags.FLAGS
flags.DEFINE_string("out", "out/demo", "Folder for the picture and the video.")
flags.DEFINE_list("play", list(motions.MOTIONS), "Motions to play.")
flags.DEFINE_integer("key_poses", 6, "Key poses per motion in the contact sheet.")
flags.DEFINE_integer("cycles", 2, "Cycles of each motion in the video.")
flags.DEFINE_integer("width", 320, "Frame width.")
flags.DEFINE_integer("height", 240, "Frame height.")
flags.DEFINE_integer("fps", 30, "Video frames per second.")
flags.DEFINE_string("camera", "walker/side", "Camera to render from.")


class MotionPlayer:
  """Poses the walker kinematically along a motion's reference and renders it."""

  def __init__(self, width, height, camera):
    render.check_gl()
    self.physics, self.walker, _ = build_model()
    self.index = ModelIndex.from_physics(self.physics, self.walker)
    self.width, self.height, self.camera = width, height, camera

  def frame(self, motion, time_s):
    """The rendered frame of `motion` at `time_s` since the start of its first cycle."""
    cycles, phase = divmod(time_s / motion.period, 1.0)
    qpos, _ = batched_env.reference_qpos_qvel(
      motion, phase, 0.0, self.index, self.physics.model.qpos0, self.physics.model.nv
    )
    root = motion.root_position(np.array([phase]))[0]
    qpos[0, self.index.root_qpos.start] = root[0] + cycles * motion.speed * motion.period
    qpos[0, self.index.root_qpos.start + 1] = root[1]
    self.physics.data.qpos[:] = qpos[0]
    self.physics.forward()
    return self.physics.render(self.height, self.width, camera_id=self.camera)

  def close(self):
    self.physics.free()


def main(argv):
  del argv
  chosen = [motions.get(name) for name in FLAGS.play]
  os.makedirs(FLAGS.out, exist_ok=True)
  player = MotionPlayer(FLAGS.width, FLAGS.height, FLAGS.camera)
  try:
    rows, labels = [], []
    for motion in tqdm(chosen, desc="key poses"):
      phases = np.arange(FLAGS.key_poses) / FLAGS.key_poses
      row = [
        render.label(player.frame(motion, p * motion.period), f"phase {p:.2f}") for p in phases
      ]
      rows.append(row)
      labels.append(f"{motion.name}  phase 0.00  ({motion.period:.2f} s cycle)")
    sheet_path = os.path.join(FLAGS.out, "motions.png")
    render.save_image(sheet_path, render.contact_sheet(rows, labels))

    frames = []
    for motion in tqdm(chosen, desc="video"):
      count = max(2, round(FLAGS.cycles * motion.period * FLAGS.fps))
      for i in range(count):
        frame = player.frame(motion, i / FLAGS.fps)
        frames.append(render.label(frame, f"{motion.name}  t={i / FLAGS.fps:.2f} s"))
    video_path = os.path.join(FLAGS.out, "motions.mp4")
    render.save_video(video_path, frames, fps=FLAGS.fps)
  finally:
    player.close()
  summary = {
    "contact_sheet": sheet_path,
    "video": video_path,
    "motions": FLAGS.play,
    "frames": len(frames),
  }
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
