"""Your motion in a task: goal reach, bounding while the target is far.

    python -m examples.bound_task --templates_dir=my_templates \
        --tensor=out/tensors/goal_bound.npz --episodes=10

The unified controller over the shipped templates and yours (`templates.load_all`) and
the grown tensor (`storage.load_for` takes any file that holds the vocabulary, in any
order) drives the `goal_reach` task through its planner, with your motion as the far one:
it bounds towards a far target, trots near it and stands on it. Prints each episode's
outcome and transitions, and the success rate. Only the public API is used.
"""

import json

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import tasks, templates
from tmt_dmc.tasks import planners
from tmt_dmc.tensor import storage
from tmt_dmc.unified import ComposerRunner, UnifiedController

VOCABULARY = ("trot", "canter", "stand", "sit", "bound")


def controller(vocabulary, templates_dir, tensor_path):
  """The unified controller of `vocabulary`: your templates from `templates_dir`, the
  shipped ones for the rest, and the tensor at `tensor_path`, checked against them all."""
  loaded = templates.load_all(vocabulary, templates_dir)
  return UnifiedController(loaded, storage.load_for(loaded, tensor_path))


def episode(unified, seed, far_motion="bound", time_limit=40.0, distance=(5.0, 10.0)):
  """One goal-reach episode (target `distance` m away) planned with `far_motion` when far;
  returns its metrics (success, time, transitions)."""
  env = tasks.load(
    "goal_reach",
    random_state=seed,
    vocabulary=tuple(unified.templates),
    distance_min=distance[0],
    distance_max=distance[1],
    environment_kwargs={"time_limit": time_limit},
  )
  try:
    planner = planners.GoalReachPlanner(unified, ComposerRunner(env), far_motion=far_motion)
    return planners.run_episode(env, unified, planner)["metrics"]
  finally:
    env.close()


def main(argv):
  del argv
  torch.set_num_threads(1)
  try:
    unified = controller(FLAGS.vocab, FLAGS.templates_dir, FLAGS.tensor)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(str(error)) from error
  if FLAGS.far_motion not in unified.templates:
    raise app.UsageError(f"--far_motion={FLAGS.far_motion} is not of --vocab={FLAGS.vocab}")
  outcomes = []
  for seed in range(FLAGS.seed, FLAGS.seed + FLAGS.episodes):
    metrics = episode(unified, seed, FLAGS.far_motion, distance=(FLAGS.distance_min, 10.0))
    print(f"seed {seed}: success {metrics['success']}, transitions {metrics['transitions']}")
    outcomes.append(bool(metrics["success"]))
  print(json.dumps({"episodes": len(outcomes), "success_rate": float(np.mean(outcomes))}))


if __name__ == "__main__":
  FLAGS = flags.FLAGS
  flags.DEFINE_list("vocab", list(VOCABULARY), "Motions of the controller: names.")
  flags.DEFINE_string("templates_dir", None, "Folder of your templates (<motion>.pt).")
  flags.DEFINE_string("tensor", None, "The tensor file holding the vocabulary.")
  flags.DEFINE_string("far_motion", "bound", "The motion the planner plays while far.")
  flags.DEFINE_integer("episodes", 10, "Episodes, one seed each.")
  flags.DEFINE_integer("seed", 0, "First seed.")
  flags.DEFINE_float("distance_min", 5.0, "Nearest target, m (the farthest is 10 m).")
  flags.mark_flag_as_required("tensor")
  app.run(main)
