"""Command line: evaluate a template under pushes (see `tmt_dmc.templates.robustness`).

    python -m tmt_dmc.templates.evaluate --motion=trot --episodes=100 --seed=0 \\
        --push_dv=0.5 --json_out=out/eval_trot.json

The JSON's "fidelity" holds the unpushed fidelity metrics and their bars
(`tmt_dmc.templates.fidelity`); --nofidelity leaves them out.
"""

import json
import os

import torch
from absl import app, flags

from tmt_dmc import utils
from tmt_dmc.templates import controller as template_controller
from tmt_dmc.templates import fidelity
from tmt_dmc.templates.robustness import check_protocol, evaluate

FLAGS = flags.FLAGS
flags.DEFINE_string("motion", "trot", "Template to evaluate: its motion's name.")
flags.DEFINE_string("templates_dir", None, "Folder of your own templates (<motion>.pt).")
flags.DEFINE_string("checkpoint", None, "A checkpoint path (default: the shipped template).")
flags.DEFINE_integer("episodes", 100, "Episodes (batched worlds).")
flags.DEFINE_integer("seed", 0, "Seed.")
flags.DEFINE_float("seconds", 20.0, "Episode length.")
flags.DEFINE_float("push_dv", 0.5, "Push: torso speed change, m/s.")
flags.DEFINE_float("push_interval", 2.0, "Seconds between pushes.")
flags.DEFINE_float(
  "recovered_pose_error", 0.2, "RMS joint error (rad) that counts as back in the cycle."
)
flags.DEFINE_string("json_out", None, "Where to write the figures.")
flags.DEFINE_string(
  "video_out", None, "Optional mp4 of one pushed episode, with a gait diagram beside it as .png."
)
flags.DEFINE_float("video_seconds", 6.0, "Length of the video episode.")
flags.DEFINE_bool(
  "fidelity", True, "Also measure motion fidelity unpushed (see tmt_dmc.templates.fidelity)."
)
flags.DEFINE_integer("fidelity_worlds", 16, "Unpushed worlds per directive for fidelity.")
flags.DEFINE_float("fidelity_seconds", 4.0, "Measured seconds of fidelity, after a 1 s warm-up.")


def check_flags():
  """Every flag checked before any work, naming the flag and what it takes."""
  names = {name: f"--{name}" for name in ("episodes", "seconds", "push_dv", "push_interval")}
  names["recovered_pose_error"] = "--recovered_pose_error"
  check_protocol(
    FLAGS.episodes,
    FLAGS.seconds,
    FLAGS.push_dv,
    FLAGS.push_interval,
    FLAGS.recovered_pose_error,
    names=names,
    error=app.UsageError,
  )
  utils.check_count("--seed", FLAGS.seed, minimum=0, error=app.UsageError)
  utils.check_finite("--video_seconds", FLAGS.video_seconds, 0.025, error=app.UsageError)
  utils.check_count("--fidelity_worlds", FLAGS.fidelity_worlds, error=app.UsageError)
  utils.check_finite("--fidelity_seconds", FLAGS.fidelity_seconds, 0.025, error=app.UsageError)
  for flag in ("json_out", "video_out"):
    if FLAGS[flag].value:
      utils.check_writable(FLAGS[flag].value, f"--{flag}", error=app.UsageError)


def main(argv):
  del argv
  check_flags()
  torch.set_num_threads(1)
  try:
    template = template_controller.load(
      FLAGS.checkpoint or FLAGS.motion, None if FLAGS.checkpoint else FLAGS.templates_dir
    )
  except (ValueError, FileNotFoundError) as error:
    raise app.UsageError(f"--checkpoint: {error}" if FLAGS.checkpoint else str(error)) from error
  result = evaluate(
    template,
    FLAGS.episodes,
    FLAGS.seed,
    FLAGS.seconds,
    FLAGS.push_dv,
    FLAGS.push_interval,
    FLAGS.recovered_pose_error,
  )
  if FLAGS.video_out:
    from tmt_dmc.templates import video

    diagram = os.path.splitext(FLAGS.video_out)[0] + "_footfalls.png"
    episode = video.write_video(
      template,
      FLAGS.video_out,
      diagram,
      seconds=FLAGS.video_seconds,
      push_dv=FLAGS.push_dv,
      push_interval=FLAGS.push_interval,
      seed=FLAGS.seed,
    )
    result["video"] = {"path": FLAGS.video_out, "footfalls": diagram, "fallen": episode["fallen"]}
    if result["contacts_by_phase"] is not None:
      by_phase = os.path.splitext(FLAGS.video_out)[0] + "_contacts_by_phase.png"
      video.contacts_by_phase_plot(by_phase, result["contacts_by_phase"], template.motion)
      result["video"]["contacts_by_phase"] = by_phase
  if FLAGS.fidelity:
    # Its own unpushed worlds, after the pushed figures: those stay as they were.
    result["fidelity"] = fidelity.measure(
      template, FLAGS.fidelity_worlds, FLAGS.fidelity_seconds, seed=FLAGS.seed
    )
  text = json.dumps(result, indent=2)
  print(text)
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
