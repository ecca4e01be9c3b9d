"""Success rate of the unified controller on a Composer task, over many seeds.

    python -m tmt_dmc.tasks.evaluate --task=hole_jump --episodes=100 --seed=0 \
        --hole_width=0.6 --json_out=out/hole_jump.json
    python -m tmt_dmc.tasks.evaluate --task=hole_jump --holes=2 --platform_length=6 ...
    python -m tmt_dmc.tasks.evaluate --task=goal_reach --episodes=100 --seed=0 \
        --distance_min=3 --distance_max=10 --json_out=out/goal_reach.json
"""

import json

import torch
from absl import app, flags

from tmt_dmc import utils
from tmt_dmc.tasks.evaluation import VOCABULARIES, evaluate_task, make_controller
from tmt_dmc.tasks.hole_jump import MAX_HOLE_WIDTH
from tmt_dmc.tensor import storage

FLAGS = flags.FLAGS
flags.DEFINE_enum("task", "hole_jump", ["hole_jump", "goal_reach"], "Task to evaluate.")
flags.DEFINE_integer("episodes", 100, "Episodes (one seed each).")
flags.DEFINE_integer("seed", 0, "First seed.")
flags.DEFINE_float("hole_width", 0.6, "hole_jump: hole width, m.")
flags.DEFINE_integer("holes", 1, "hole_jump: number of holes.")
flags.DEFINE_float("platform_length", 4.0, "hole_jump: platform length after each hole, m.")
flags.DEFINE_float("distance_min", 3.0, "goal_reach: nearest target, m.")
flags.DEFINE_float("distance_max", 10.0, "goal_reach: farthest target, m.")
flags.DEFINE_list("vocab", None, "Motions (default: trot,canter,jump or trot,canter,stand,sit).")
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for the vocabulary).")
flags.DEFINE_string("json_out", None, "Where to write the results.")


def check_flags():
  """The flags checked before any work, naming each and what it takes; the vocabulary."""
  usage = {"error": app.UsageError}
  utils.check_count("--episodes", FLAGS.episodes, **usage)
  utils.check_count("--seed", FLAGS.seed, minimum=0, **usage)
  if FLAGS.task == "hole_jump":
    utils.check_finite(
      "--hole_width", FLAGS.hole_width, 0.0, MAX_HOLE_WIDTH, low_open=True, **usage
    )
    utils.check_count("--holes", FLAGS.holes, **usage)
    utils.check_finite("--platform_length", FLAGS.platform_length, 0.0, low_open=True, **usage)
  else:
    low = utils.check_finite("--distance_min", FLAGS.distance_min, 0.0, low_open=True, **usage)
    utils.check_finite("--distance_max", FLAGS.distance_max, low, **usage)
  vocabulary = VOCABULARIES[FLAGS.task] if FLAGS.vocab is None else FLAGS.vocab
  vocabulary = storage.check_vocabulary(vocabulary, "--vocab", **usage)
  if FLAGS.json_out:
    utils.check_writable(FLAGS.json_out, "--json_out", **usage)
  return vocabulary


def main(argv):
  del argv
  vocabulary = check_flags()
  torch.set_num_threads(1)
  try:
    controller = make_controller(vocabulary, tensor_path=FLAGS.tensor)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(str(error)) from error
  if FLAGS.task == "hole_jump":
    task_kwargs = {"hole_width": FLAGS.hole_width}
    if FLAGS.holes != 1 or FLAGS.platform_length != 4.0:
      task_kwargs.update(holes=FLAGS.holes, platform_length=FLAGS.platform_length)
  else:
    task_kwargs = {"distance_min": FLAGS.distance_min, "distance_max": FLAGS.distance_max}
  result = evaluate_task(controller, FLAGS.task, FLAGS.episodes, FLAGS.seed, **task_kwargs)
  summary = {k: v for k, v in result.items() if k not in ("episodes_detail", "jump_plans")}
  print(json.dumps(summary, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
