"""The README's main job.

    MUJOCO_GL=osmesa python -m tmt_dmc.demo --out=out/demo                  # hole jump
    MUJOCO_GL=osmesa python -m tmt_dmc.demo --task=goal_reach --out=out/demo
    MUJOCO_GL=osmesa python -m tmt_dmc.demo --task=motions --out=out/demo   # the motions
    MUJOCO_GL=osmesa python -m tmt_dmc.demo --task=motions --character=biped --out=out/demo

`--task=motions` writes `motions.png`, a contact sheet of each motion's key poses (one
row a motion, one column a phase), and `motions.mp4`, two cycles of each motion played on
the walker with its reference root motion.

`--task=hole_jump` (or `goal_reach`, or any registered task with a planner) runs the
unified controller (shipped templates and tensor of the task's vocabulary, or
`--controller`) with the task's planner, prints the outcome (success, time, transitions),
and writes `<task>.mp4` (from `--camera`, at `--fps` in real time), `<task>_timeline.png`
(the active motion, its phase and the switch points) and the outcome as JSON
(`--json_out`). The task's options (`--hole_width`, ...) are flags, their defaults the
task's own.

`--character` picks the walker: the motions played are that character's, and a task runs on
the vocabulary of every motion registered for it (`--task=goal_reach --character=biped`:
walk, jog, run and stand), with that vocabulary's shipped templates and tensor.

Each stage is printed as it starts, with the seconds elapsed; the planner's measurements
of the templates (the hole jump's footprints, a minute or two) show a bar and are kept in
`--cache_dir` for the next run.
"""

import json
import os

import numpy as np
from absl import app, flags

from tmt_dmc import motions, progress, render, tasks, utils
from tmt_dmc.sim import env as batched_env
from tmt_dmc.sim.physics import ModelIndex, build_model
from tmt_dmc.tasks.planners import jump_footprint

FLAGS = flags.FLAGS
flags.DEFINE_string(
  "task",
  "hole_jump",
  "What to show: motions (the motion gallery), or a task with a planner "
  f"({', '.join(tasks.names(with_planner=True))}).",
)
flags.DEFINE_string("out", "out/demo", "Folder for the picture and the video.")
# Seed 0 of the default hole (one body length) is one of the shipped controller's successes.
flags.DEFINE_integer("seed", 0, "Seed of the task episode.")
flags.DEFINE_string("json_out", None, "Where to write the task's outcome as JSON.")
flags.DEFINE_list(
  "play", list(motions.MOTIONS), "--task=motions: motions to play (names or .npz clip paths)."
)
flags.DEFINE_string(
  "character",
  None,
  "The walker (a registered character): --task=motions plays its motions unless --play is "
  "given, a task runs on the vocabulary of its registered motions (default: the task's own).",
)
flags.DEFINE_integer("key_poses", 6, "Key poses per motion in the contact sheet.")
flags.DEFINE_integer("cycles", 2, "Cycles of each motion in the video.")
flags.DEFINE_integer("width", 320, "Frame width.")
flags.DEFINE_integer("height", 240, "Frame height.")
flags.DEFINE_integer("fps", 30, "Video frames per second (of simulated time: real time).")
flags.DEFINE_string(
  "camera",
  "walker/side",
  "Camera to render from; every task has walker/side, walker/back, walker/egocentric and "
  "top_camera.",
)
flags.DEFINE_string(
  "controller", None, "A saved unified controller (UnifiedController.save) to drive the task."
)
flags.DEFINE_string("cache_dir", jump_footprint.DEFAULT_CACHE_DIR, jump_footprint.CACHE_DIR_HELP)
tasks.define_flags()


class MotionPlayer:
  """Poses a motion's walker kinematically along its reference and renders it."""

  def __init__(self, width, height, camera):
    render.check_gl()
    self.width, self.height, self.camera = width, height, camera
    self._models = {}  # character name -> (physics, index): one model per character

  def _model(self, character):
    if character not in self._models:
      physics, walker, _ = build_model(character=character)
      render.check_camera(physics, self.camera)
      self._models[character] = (physics, ModelIndex.from_physics(physics, walker, character))
    return self._models[character]

  def frame(self, motion, time_s):
    """The rendered frame of `motion` at `time_s` since the start of its first cycle."""
    physics, index = self._model(motion.character)
    cycles, phase = divmod(time_s / motion.period, 1.0)
    qpos, _ = batched_env.reference_qpos_qvel(
      motion, phase, 0.0, index, physics.model.qpos0, physics.model.nv
    )
    root = motion.root_position(np.array([phase]))[0]
    qpos[0, index.root_qpos.start] = root[0] + cycles * motion.speed * motion.period
    qpos[0, index.root_qpos.start + 1] = root[1]
    physics.data.qpos[:] = qpos[0]
    physics.forward()
    return physics.render(self.height, self.width, camera_id=self.camera)

  def close(self):
    for physics, _ in self._models.values():
      physics.free()


def timeline_plot(path, timeline, transitions, title, spans=()):
  """The active motion and its phase over time, with the switch points; `spans`:
  (start s, end s, label) intervals to shade, e.g. the torso above a hole."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  names = sorted(set(timeline["motion"]), key=timeline["motion"].index)
  levels = [names.index(m) for m in timeline["motion"]]
  figure, (top, bottom) = plt.subplots(2, 1, figsize=(9, 4.2), sharex=True)
  top.step(timeline["time"], levels, where="post", color="#7a4a1e")
  top.set_yticks(range(len(names)), names)
  top.set_title(title, fontsize=10)
  bottom.plot(timeline["time"], timeline["phase"], ".", markersize=2, color="#1f5f8b")
  bottom.set_ylabel("phase")
  bottom.set_xlabel("time (s)")
  end_time = timeline["time"][-1] if timeline["time"] else 1.0
  for when, source, destination, _ in transitions:
    for ax in (top, bottom):
      ax.axvline(when, color="red", linewidth=0.8, alpha=0.6)
    # Inside the axes, beside the line: on its left near the right edge, where it would clip.
    left = when > 0.85 * end_time
    top.annotate(
      f"{source}→{destination} at {when:.2f} s",
      (when, 0.5),
      xycoords=("data", "axes fraction"),
      xytext=(-3 if left else 3, 0),
      textcoords="offset points",
      ha="right" if left else "left",
      va="center",
      fontsize=7,
      rotation=90,
      color="#a01010",
      bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none", "pad": 0.5},
    )
  for start, end, label in spans:
    for ax in (top, bottom):
      ax.axvspan(start, end, color="#444444", alpha=0.15, linewidth=0)
    top.annotate(
      label,
      (end, 0.05),
      xycoords=("data", "axes fraction"),
      xytext=(2, 0),
      textcoords="offset points",
      fontsize=7,
    )
  top.set_ylim(-0.4, len(names) - 0.6)
  figure.tight_layout()
  figure.savefig(path, dpi=110)
  plt.close(figure)


def task_vocabulary(entry, character=None):
  """The motions a task runs on: its own, or with `character` (a registered character's
  name) every motion registered for that character."""
  if character is None:
    return entry.vocabulary
  from tmt_dmc import characters

  own = characters.get(character).name
  if own == motions.get(entry.vocabulary[0]).character:
    return entry.vocabulary
  return motions.names(own)


def _controller(vocabulary, stage):
  """The unified controller of `vocabulary`: `--controller`, or the shipped one."""
  from tmt_dmc.unified import make_controller

  listed = ", ".join(vocabulary)
  if FLAGS.controller:
    from tmt_dmc import artifact

    stage(f"loading the controller {FLAGS.controller} ({listed})")
    return artifact.load_from_flag(FLAGS.controller, vocabulary)
  stage(f"loading the shipped templates and tensor ({listed})")
  return make_controller(vocabulary)


def run_task(task, stage=None):
  """Plays one episode of `task` with its planner; writes its video, timeline and outcome.
  stage: a `progress.Stages` to report each stage to."""
  # Loaded here: the motion gallery needs no templates or tensor.
  from tmt_dmc.tasks import episodes, planners
  from tmt_dmc.unified import ComposerRunner

  stage = stage or progress.Stages()
  render.check_gl()
  entry = episodes.planned_task(task)
  vocabulary = task_vocabulary(entry, FLAGS.character)
  controller = _controller(vocabulary, stage)
  options = tasks.options_from_flags(entry)
  stage(f"building the task {task} (seed {FLAGS.seed})")
  env = entry.load(random_state=FLAGS.seed, vocabulary=vocabulary, **options)
  try:
    render.check_camera(env.physics, FLAGS.camera)
  except ValueError as error:
    env.close()
    raise app.UsageError(str(error)) from error
  runner = ComposerRunner(env)
  planner = entry.planner(controller, runner)
  stage(
    f"playing the episode ({env.task.describe()}), rendering {FLAGS.width}x{FLAGS.height} at "
    f"{FLAGS.fps} fps from {FLAGS.camera}; on its first plan the planner measures what it "
    "needs of the templates, unless "
    + (f"kept in {FLAGS.cache_dir} already" if FLAGS.cache_dir else "--cache_dir is given")
  )
  before = jump_footprint.use_cache_dir(FLAGS.cache_dir or None)
  try:
    result = planners.run_episode(
      env,
      controller,
      planner,
      render=(FLAGS.height, FLAGS.width, FLAGS.camera),
      fps=FLAGS.fps,
      progress=f"{task} episode",
    )
  finally:  # the process's setting as it was, for a caller that goes on (a test)
    jump_footprint.use_cache_dir(before)
  landmarks, detail = env.task.landmarks(), env.task.describe()
  env.close()
  metrics = result["metrics"]
  os.makedirs(FLAGS.out, exist_ok=True)
  video = os.path.join(FLAGS.out, f"{task}.mp4")
  stage(f"writing the video {video} ({len(result['frames'])} frames)")
  render.save_video(video, result["frames"], fps=FLAGS.fps)
  plot = os.path.join(FLAGS.out, f"{task}_timeline.png")
  stage(f"drawing the timeline {plot}")
  outcome = "success" if metrics["success"] else ("fell" if metrics["fallen"] else "timed out")
  # When the torso was above each landmark (each hole): the crossing, against the switches.
  spans = []
  times, x = np.array(result["timeline"]["time"]), np.array(result["timeline"]["x"])
  for start, end, label in landmarks:
    over = times[(x >= start) & (x <= end)]
    if len(over):
      spans.append((float(over[0]), float(over[-1]), f"over {label}"))
  timeline_plot(
    plot,
    result["timeline"],
    metrics["transitions"],
    f"{task.replace('_', ' ')}, {detail}: {outcome} in {metrics['time_s']:.2f} s",
    spans,
  )
  summary = {
    "task": task,
    "success": metrics["success"],
    "time_s": metrics["time_s"],
    "transitions": metrics["transitions"],
    **planner.episode_summary(),
    "video": video,
    "timeline": plot,
  }
  stage("done")
  print(json.dumps(summary, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, summary)


def _check_shipped(vocabulary):
  """A UsageError unless every motion of `vocabulary` has a shipped template."""
  from tmt_dmc.templates import checkpoint  # noqa: PLC0415 - the gallery needs no templates

  missing = [name for name in vocabulary if not os.path.exists(checkpoint.shipped_path(name))]
  if missing:
    raise app.UsageError(
      f"--task={FLAGS.task}: no shipped template of {', '.join(missing)} (the task's "
      f"vocabulary is {', '.join(vocabulary)}); train each (python -m "
      "tmt_dmc.templates.train --motion=NAME --templates_dir=DIR), build their tensor "
      f"(python -m tmt_dmc.tensor.build --vocab={','.join(vocabulary)} --templates_dir=DIR), "
      "save their unified controller (UnifiedController.save, docs/using.md) and pass it "
      "as --controller"
    )


def check_flags():
  """The flags checked before any work (an episode takes minutes), naming each."""
  usage = {"error": app.UsageError}
  for name in ("key_poses", "cycles", "width", "height", "fps"):
    utils.check_count(f"--{name}", FLAGS[name].value, **usage)
  utils.check_count("--seed", FLAGS.seed, minimum=0, **usage)
  if FLAGS.character is not None:
    from tmt_dmc import characters

    try:
      characters.get(FLAGS.character)
    except ValueError as error:
      raise app.UsageError(f"--character: {error}") from error
  if FLAGS.task == "motions":
    played_motions()  # registered names or .npz clips
  else:
    from tmt_dmc.tasks import episodes  # noqa: PLC0415 - the gallery needs no templates

    try:  # the task and its options (`--hole_width`, ...), before the minutes of an episode
      entry = episodes.planned_task(FLAGS.task)
      vocabulary = task_vocabulary(entry, FLAGS.character)
      tasks.check_options(entry, tasks.options_from_flags(entry), vocabulary)
    except ValueError as error:
      raise app.UsageError(str(error)) from error
    if FLAGS.controller is None:
      _check_shipped(vocabulary)
  utils.check_writable(FLAGS.out, "--out", folder=True, **usage)
  if FLAGS.cache_dir:
    utils.check_writable(FLAGS.cache_dir, "--cache_dir", folder=True, **usage)
  if FLAGS.json_out:
    utils.check_writable(FLAGS.json_out, "--json_out", **usage)


def main(argv):
  del argv
  stage = progress.Stages()
  stage(f"checking the flags (--task={FLAGS.task})")
  check_flags()
  if FLAGS.task != "motions":
    run_task(FLAGS.task, stage)
    return
  run_gallery(stage)


def played_motions():
  """The names --task=motions plays: `--play`, or `--character`'s motions when --play is
  left at its default."""
  if FLAGS.character is not None and list(FLAGS.play) == list(FLAGS["play"].default):
    return motions.names(FLAGS.character)
  return motions.names_from_flag(FLAGS.play, "--play")


def run_gallery(stage):
  """--task=motions: the contact sheet and the video of the motions played."""
  names = played_motions()
  chosen = [motions.get(name) for name in names]
  os.makedirs(FLAGS.out, exist_ok=True)
  player = MotionPlayer(FLAGS.width, FLAGS.height, FLAGS.camera)
  try:
    stage(f"posing {len(chosen)} motions for the contact sheet")
    rows, labels = [], []
    for motion in progress.bar(chosen, "motions", "key poses, a motion at a time"):
      phases = np.arange(FLAGS.key_poses) / FLAGS.key_poses
      row = [
        render.label(player.frame(motion, p * motion.period), f"phase {p:.2f}") for p in phases
      ]
      rows.append(row)
      labels.append(f"{motion.name}  phase 0.00  ({motion.period:.2f} s cycle)")
    sheet_path = os.path.join(FLAGS.out, "motions.png")
    render.save_image(sheet_path, render.contact_sheet(rows, labels))

    stage(f"playing {len(chosen)} motions for the video, {FLAGS.cycles} cycles each")
    frames = []
    for motion in progress.bar(chosen, "motions", "video, a motion at a time"):
      count = max(2, round(FLAGS.cycles * motion.period * FLAGS.fps))
      for i in range(count):
        frame = player.frame(motion, i / FLAGS.fps)
        frames.append(render.label(frame, f"{motion.name}  t={i / FLAGS.fps:.2f} s"))
    video_path = os.path.join(FLAGS.out, "motions.mp4")
    stage(f"writing the video {video_path} ({len(frames)} frames)")
    render.save_video(video_path, frames, fps=FLAGS.fps)
  finally:
    player.close()
  summary = {
    "contact_sheet": sheet_path,
    "video": video_path,
    "motions": list(names),
    "frames": len(frames),
  }
  stage("done")
  print(json.dumps(summary, indent=2))


if __name__ == "__main__":
  app.run(main)
