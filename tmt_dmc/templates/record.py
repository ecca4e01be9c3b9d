"""Records a trained template's own cycles as a reference clip (`templates.recording`).

    MUJOCO_GL=osmesa python -m tmt_dmc.templates.record --checkpoint=runs/canter/checkpoint.pt \
        --name=canter_recorded --out=out/clips/canter_recorded.npz

Runs the template unpushed at each stride speed of its motion (or `--speeds`), averages
its states over phase into a cycle (a stride family for several speeds) and writes it in the
clip format, with a JSON of the figures beside it: per speed the alive rate and mean speed
run, and the recorded and the original reference's duty and flight. Train on the clip with
`templates.train --motion=<clip> --init_from=<checkpoint>`.
"""

import json
import os

from absl import app, flags

from tmt_dmc import motions, utils
from tmt_dmc.templates import controller as template_controller
from tmt_dmc.templates import recording

FLAGS = flags.FLAGS
flags.DEFINE_string("checkpoint", None, "The template: a checkpoint path, or a motion's name.")
flags.DEFINE_string("templates_dir", None, "Folder of your own templates (<motion>.pt).")
flags.DEFINE_string("out", None, "Where to write the clip (.npz).")
flags.DEFINE_string("name", None, "The recorded motion's name (default <motion>_recorded).")
flags.DEFINE_list("speeds", None, "Forward speeds, m/s (default: the motion's strides).")
flags.DEFINE_list(
  "speed_range", None, "The clip's speed directive range, low,high m/s (default: the template's)."
)
flags.DEFINE_integer("worlds", 32, "Unpushed worlds per speed.")
flags.DEFINE_float("seconds", 4.0, "Measured seconds per world, after the warm-up.")
flags.DEFINE_float("warmup", 1.0, "Seconds run before measuring.")
flags.DEFINE_integer("bins", recording.DEFAULT_BINS, "Phase samples of the recorded cycle.")
flags.DEFINE_float("smoothing", recording.DEFAULT_SMOOTHING, "Gaussian width over phase, bins.")
flags.DEFINE_integer("seed", 0, "Seed of the worlds' phases.")
flags.DEFINE_bool("overwrite", False, "Replace an existing clip at --out.")
flags.DEFINE_bool(
  "shared_footfalls", False, "Give every speed's cycle the nominal speed's footfalls."
)
flags.mark_flags_as_required(["checkpoint", "out"])


def _report(template, motion, figures):
  """The JSON figures: per speed what was run, and both references' footfalls."""
  rows = []
  for row in figures:
    speed = row["speed"]
    rows.append(
      {
        **row,
        "recorded": recording.footfall_summary(motion, speed),
        "original": recording.footfall_summary(template.motion, speed),
      }
    )
  return {
    "template": template.motion.name,
    "recorded_motion": motion.name,
    "period": motion.period,
    "speed_range": [float(v) for v in motion.speed_range],
    "by_speed": rows,
    "code_version": utils.code_version(),
  }


def main(argv):
  del argv
  if not FLAGS.out.endswith(".npz"):
    raise app.UsageError(f"--out must be a .npz clip path; got {FLAGS.out!r}")
  if os.path.exists(FLAGS.out) and not FLAGS.overwrite:
    raise app.UsageError(f"--out {FLAGS.out} exists; pass --overwrite to replace it")
  try:
    template = template_controller.load(FLAGS.checkpoint, FLAGS.templates_dir)
    speeds = None if FLAGS.speeds is None else [float(s) for s in FLAGS.speeds]
    speed_range = None if FLAGS.speed_range is None else [float(s) for s in FLAGS.speed_range]
    speeds, _, speed_range = recording.checked_speeds(template, speeds, speed_range)
  except ValueError as error:
    raise app.UsageError(f"--checkpoint/--speeds/--speed_range: {error}") from error
  name = FLAGS.name or f"{template.motion.name}_recorded"
  if name in motions.names():
    raise app.UsageError(f"--name {name!r} is a registered motion's; choose another")
  motion, figures = recording.record(
    template,
    speeds=speeds,
    worlds=FLAGS.worlds,
    seconds=FLAGS.seconds,
    warmup=FLAGS.warmup,
    seed=FLAGS.seed,
    bins=FLAGS.bins,
    smoothing=FLAGS.smoothing,
    name=name,
    speed_range=speed_range,
    shared_footfalls=FLAGS.shared_footfalls,
  )
  os.makedirs(os.path.dirname(os.path.abspath(FLAGS.out)), exist_ok=True)
  motions.save_clip(motion, FLAGS.out)
  report = _report(template, motion, figures)
  with utils.atomic_write(FLAGS.out[: -len(".npz")] + ".json", "w") as file:
    json.dump(report, file, indent=1)
  print(json.dumps(report, indent=1))


if __name__ == "__main__":
  app.run(main)
