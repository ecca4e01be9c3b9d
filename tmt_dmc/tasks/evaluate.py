"""Success rate of the unified controller on a Composer task, over many seeds.

    python -m tmt_dmc.tasks.evaluate --task=hole_jump --episodes=100 --seed=0 \
        --hole_width=0.645 --json_out=out/hole_jump.json
    python -m tmt_dmc.tasks.evaluate --task=hole_jump --holes=2 --platform_length=6 ...
    python -m tmt_dmc.tasks.evaluate --task=goal_reach --episodes=100 --seed=0 \
        --distance_min=3 --distance_max=10 --json_out=out/goal_reach.json

Any registered task with a planner can be evaluated; its options (`--hole_width`, ...)
are flags, their defaults the task's own (`tmt_dmc.tasks.registry`).
"""

import json

import torch
from absl import app, flags

from tmt_dmc import tasks, utils
from tmt_dmc.tasks.episodes import evaluate_task, planned_task
from tmt_dmc.tasks.planners import jump_footprint
from tmt_dmc.tensor import storage
from tmt_dmc.unified import make_controller

FLAGS = flags.FLAGS
flags.DEFINE_string(
  "task",
  "hole_jump",
  "Task to evaluate: a registered task with a planner "
  f"({', '.join(tasks.names(with_planner=True))}).",
)
flags.DEFINE_integer("episodes", 100, "Episodes (one seed each).")
flags.DEFINE_integer("seed", 0, "First seed.")
flags.DEFINE_list("vocab", None, "Motions (default: the task's, e.g. trot,canter,jump).")
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for the vocabulary).")
flags.DEFINE_string("json_out", None, "Where to write the results.")
flags.DEFINE_string(
  "controller",
  None,
  "A saved unified controller (UnifiedController.save) to evaluate instead of the shipped "
  "templates and --tensor; it needs a template of every --vocab motion.",
)
flags.DEFINE_string("cache_dir", jump_footprint.DEFAULT_CACHE_DIR, jump_footprint.CACHE_DIR_HELP)
tasks.define_flags()


def check_flags():
  """The flags checked before any work, naming each and what it takes: (the task's registry
  entry, the vocabulary, the task's options)."""
  usage = {"error": app.UsageError}
  utils.check_count("--episodes", FLAGS.episodes, **usage)
  utils.check_count("--seed", FLAGS.seed, minimum=0, **usage)
  try:
    entry = planned_task(FLAGS.task)
  except ValueError as error:
    raise app.UsageError(f"--task: {error}") from error
  options = tasks.options_from_flags(entry)
  vocabulary = entry.vocabulary if FLAGS.vocab is None else FLAGS.vocab
  vocabulary = storage.check_vocabulary(vocabulary, "--vocab", **usage)
  try:  # the task's own checks of its options, before any episode runs
    tasks.check_options(entry, options, vocabulary)
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  if FLAGS.json_out:
    utils.check_writable(FLAGS.json_out, "--json_out", **usage)
  if FLAGS.cache_dir:
    utils.check_writable(FLAGS.cache_dir, "--cache_dir", folder=True, **usage)
  return entry, vocabulary, options


def main(argv):
  del argv
  entry, vocabulary, options = check_flags()
  torch.set_num_threads(1)
  if FLAGS.controller:
    from tmt_dmc import artifact

    controller = artifact.load_from_flag(FLAGS.controller, vocabulary)
  else:
    try:
      controller = make_controller(vocabulary, tensor_path=FLAGS.tensor)
    except (FileNotFoundError, ValueError) as error:
      raise app.UsageError(str(error)) from error
  jump_footprint.use_cache_dir(FLAGS.cache_dir or None)
  result = evaluate_task(
    controller, entry.name, FLAGS.episodes, FLAGS.seed, vocabulary=vocabulary, **options
  )
  # The per-episode and per-plan lists go to --json_out only.
  summary = {k: v for k, v in result.items() if not isinstance(v, list)}
  print(json.dumps(summary, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
