"""Makes a trained run's template the package's built-in one for its motion.

    python -m tmt_dmc.templates.ship --checkpoint=runs/trot/checkpoint.pt --motion=trot \
        --overwrite

The run must have been trained on the installed reference of the built-in (the same motion
hash) for its character: a run on a clip of that reference (a recorded one, under another
name) ships as the built-in once the built-in reads that clip. The weights go to
`tmt_dmc/templates/checkpoints/<motion>.pt` without the optimizer's and the random
generator's state and the embedded clip, under the built-in's name, with the run they came
from in `metadata["shipped_from"]`. Every figure that reads the template is then stale:
`bash benchmarks/rerun_figures.sh` rebuilds them.
"""

import os

from absl import app, flags

from tmt_dmc import motions
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates import controller as template_controller

FLAGS = flags.FLAGS
flags.DEFINE_string("checkpoint", None, "The run's checkpoint (.pt).")
flags.DEFINE_string("motion", None, "The built-in motion it becomes the template of.")
flags.DEFINE_bool("overwrite", False, "Replace the shipped template of --motion.")

# What a shipped template leaves behind: the training state (`--resume` needs it, a
# template does not) and the clip a run on a clip file carries (the built-in reads its own).
TRAINING_ONLY = ("optimizer", "torch_rng", "motion_clip", "content_hash", "format")


def as_builtin(payload, motion_name, where):
  """The payload of `where` (a run's checkpoint) as the shipped template of the built-in
  `motion_name`, checked to act on its installed reference.

  Raises:
    ValueError: naming `where`, for a motion that is not a built-in, or weights trained on
      another reference or character.
  """
  if motion_name not in motions.MOTIONS:
    raise ValueError(
      f"--motion: {motion_name!r} is not a built-in ({', '.join(motions.MOTIONS)}); your own "
      "motion's template stays in its --templates_dir"
    )
  checkpoint.check_weights(payload, where)
  motion = motions.get(motion_name)
  found = payload["metadata"].get("motion_hash")
  expected = checkpoint.motion_hash(motion)
  if found != expected:
    raise ValueError(
      f"{where}: trained on a reference hashing to {found}; the installed {motion_name!r} "
      f"hashes to {expected}: train on the built-in (--motion={motion_name}), or make the "
      "built-in the reference this run was trained on first"
    )
  character = payload["metadata"].get("character", motion.character)
  if character != motion.character:
    raise ValueError(
      f"{where}: a template of the {character!r} character; {motion_name!r} is the "
      f"{motion.character!r} character's"
    )
  shipped = {k: v for k, v in payload.items() if k not in TRAINING_ONLY}
  shipped["config"] = {**payload["config"], "motion": motion_name}
  shipped["metadata"] = {**payload["metadata"], "shipped_from": os.fspath(where)}
  template_controller.TemplateController(shipped, where=f"{where} as {motion_name!r}")
  return shipped


def main(argv):
  del argv
  if not FLAGS.checkpoint or not FLAGS.motion:
    raise app.UsageError("--checkpoint and --motion are required")
  target = checkpoint.shipped_path(FLAGS.motion)
  try:
    shipped = as_builtin(checkpoint.load(FLAGS.checkpoint), FLAGS.motion, FLAGS.checkpoint)
  except (ValueError, FileNotFoundError) as error:
    raise app.UsageError(str(error)) from error
  if os.path.exists(target) and not FLAGS.overwrite:
    raise app.UsageError(
      f"{target} holds the shipped {FLAGS.motion!r} template; pass --overwrite to replace it"
    )
  checkpoint.save(target, shipped)
  samples = shipped["metadata"].get("samples")
  print(
    f"wrote {target}: {FLAGS.checkpoint}, {samples} samples, motion hash "
    f"{shipped['metadata']['motion_hash']}"
  )


if __name__ == "__main__":
  app.run(main)
