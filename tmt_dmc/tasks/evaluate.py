"""Success rate of the unified controller on a Composer task, over many seeds.

    python -m tmt_dmc.tasks.evaluate --task=hole_jump --episodes=100 --seed=0 \
        --hole_width=0.6 --json_out=out/hole_jump.json
"""

import json
import os

import numpy as np
import torch
from absl import app, flags
from tqdm import tqdm

from tmt_dmc import planners, tasks, templates
from tmt_dmc.tensor import build, storage
from tmt_dmc.unified import ComposerRunner, UnifiedController

FLAGS = flags.FLAGS
flags.DEFINE_enum("task", "hole_jump", ["hole_jump"], "Task to evaluate.")
flags.DEFINE_integer("episodes", 100, "Episodes (one seed each).")
flags.DEFINE_integer("seed", 0, "First seed.")
flags.DEFINE_float("hole_width", 0.6, "hole_jump: hole width, m.")
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped trot_canter_jump one).")
flags.DEFINE_string("json_out", None, "Where to write the results.")

VOCABULARY = ("trot", "canter", "jump")


def make_controller(vocabulary=VOCABULARY, tensor_path=None):
  loaded = {name: templates.load(name) for name in vocabulary}
  path = tensor_path or build.default_path(vocabulary)
  if not os.path.exists(path):
    raise FileNotFoundError(
      f"no transition tensor at {path}; build it with python -m tmt_dmc.tensor.build "
      f"--vocab={','.join(vocabulary)}"
    )
  tensor = storage.load(path, expected_templates={n: t.content_hash for n, t in loaded.items()})
  return UnifiedController(loaded, tensor)


def evaluate_hole_jump(controller, episodes, seed, hole_width, progress=True):
  rows = []
  for episode in tqdm(range(episodes), desc="hole_jump", disable=not progress):
    env = tasks.load("hole_jump", random_state=seed + episode, hole_width=hole_width)
    runner = ComposerRunner(env)
    planner = planners.HoleJumpPlanner(controller, runner)
    result = planners.run_episode(env, controller, planner)
    rows.append(result["metrics"])
    env.close()
  successes = [row["success"] for row in rows]
  times = [row["time_s"] for row in rows if row["success"]]
  return {
    "task": "hole_jump",
    "hole_width": hole_width,
    "episodes": episodes,
    "seed": seed,
    "success_rate": float(np.mean(successes)),
    "mean_time_s": float(np.mean(times)) if times else None,
    "episodes_detail": rows,
  }


def main(argv):
  del argv
  torch.set_num_threads(1)
  controller = make_controller(tensor_path=FLAGS.tensor)
  result = evaluate_hole_jump(controller, FLAGS.episodes, FLAGS.seed, FLAGS.hole_width)
  summary = {k: v for k, v in result.items() if k != "episodes_detail"}
  print(json.dumps(summary, indent=2))
  if FLAGS.json_out:
    os.makedirs(os.path.dirname(os.path.abspath(FLAGS.json_out)), exist_ok=True)
    with open(FLAGS.json_out, "w") as handle:
      json.dump(result, handle, indent=2)


if __name__ == "__main__":
  app.run(main)
