"""Success rate of the unified controller on a Composer task, over many seeds.

    python -m tmt_dmc.tasks.evaluate --task=hole_jump --episodes=100 --seed=0 \
        --hole_width=0.6 --json_out=out/hole_jump.json
    python -m tmt_dmc.tasks.evaluate --task=goal_reach --episodes=100 --seed=0 \
        --distance_min=3 --distance_max=10 --json_out=out/goal_reach.json
"""

import json
import os

import numpy as np
import torch
from absl import app, flags
from tqdm import tqdm

from tmt_dmc import planners, tasks, templates, utils
from tmt_dmc.tensor import storage
from tmt_dmc.unified import ComposerRunner, UnifiedController

FLAGS = flags.FLAGS
flags.DEFINE_enum("task", "hole_jump", ["hole_jump", "goal_reach"], "Task to evaluate.")
flags.DEFINE_integer("episodes", 100, "Episodes (one seed each).")
flags.DEFINE_integer("seed", 0, "First seed.")
flags.DEFINE_float("hole_width", 0.6, "hole_jump: hole width, m.")
flags.DEFINE_float("distance_min", 3.0, "goal_reach: nearest target, m.")
flags.DEFINE_float("distance_max", 10.0, "goal_reach: farthest target, m.")
flags.DEFINE_list("vocab", None, "Motions (default: trot,canter,jump or trot,canter,stand,sit).")
flags.DEFINE_string("tensor", None, "Tensor file (default: the shipped one for the vocabulary).")
flags.DEFINE_string("json_out", None, "Where to write the results.")

VOCABULARIES = {
  "hole_jump": ("trot", "canter", "jump"),
  "goal_reach": ("trot", "canter", "stand", "sit"),
}
VOCABULARY = VOCABULARIES["hole_jump"]


def make_controller(vocabulary=VOCABULARY, tensor_path=None):
  loaded = {name: templates.load(name) for name in vocabulary}
  path = tensor_path or storage.default_path(vocabulary)
  if not os.path.exists(path):
    raise FileNotFoundError(
      f"no transition tensor at {path}; build it with python -m tmt_dmc.tensor.build "
      f"--vocab={','.join(vocabulary)}"
    )
  tensor = storage.load(path, expected_templates={n: t.content_hash for n, t in loaded.items()})
  return UnifiedController(loaded, tensor)


def make_planner(task, controller, runner):
  if task == "hole_jump":
    return planners.HoleJumpPlanner(controller, runner)
  far = "canter" if "canter" in controller.templates else "trot"
  return planners.GoalReachPlanner(controller, runner, far_motion=far)


def footprint_summary(footprint, min_alive):
  """The jump's measured footprint (`planners.JumpFootprint`) as JSON, with the widest
  hole it could clear at perfect timing from a run phase that survives `min_alive`."""
  usable = np.nan_to_num(footprint.alive) >= min_alive
  gaps = np.where(usable, np.nan_to_num(footprint.gap, nan=-np.inf), -np.inf)
  return {
    "widest_clearable_hole_m": float(gaps.max()) if np.isfinite(gaps.max()) else None,
    "usable_run_phases": int(usable.sum()),
    "cells": footprint.cells,
    "alive": np.round(footprint.alive, 3).tolist(),
    "takeoff_m": np.round(footprint.takeoff, 3).tolist(),
    "landing_m": np.round(footprint.landing, 3).tolist(),
    "gap_m": np.round(footprint.gap, 3).tolist(),
    "run_speed": footprint.run_speed,
    "jump_speed": footprint.jump_speed,
  }


def evaluate_task(controller, task, episodes, seed, progress=True, **task_kwargs):
  """Success rate and mean time of `task` over seeds seed .. seed + episodes - 1."""
  rows = []
  if task == "goal_reach":
    task_kwargs.setdefault("vocabulary", tuple(controller.templates))
  for episode in tqdm(range(episodes), desc=task, disable=not progress):
    env = tasks.load(task, random_state=seed + episode, **task_kwargs)
    runner = ComposerRunner(env)
    planner = make_planner(task, controller, runner)
    result = planners.run_episode(env, controller, planner)
    rows.append(result["metrics"])
    env.close()
  times = [row["time_s"] for row in rows if row["success"]]
  extra = {}
  if task == "hole_jump":
    extra["jump_footprint"] = footprint_summary(planner.footprint, planner.min_alive)
  return {
    "task": task,
    **{k: v for k, v in task_kwargs.items() if k != "vocabulary"},
    "episodes": episodes,
    "seed": seed,
    "success_rate": float(np.mean([row["success"] for row in rows])),
    "mean_time_s": float(np.mean(times)) if times else None,
    **extra,
    "episodes_detail": rows,
  }


def main(argv):
  del argv
  torch.set_num_threads(1)
  vocabulary = tuple(FLAGS.vocab or VOCABULARIES[FLAGS.task])
  controller = make_controller(vocabulary, tensor_path=FLAGS.tensor)
  if FLAGS.task == "hole_jump":
    task_kwargs = {"hole_width": FLAGS.hole_width}
  else:
    task_kwargs = {"distance_min": FLAGS.distance_min, "distance_max": FLAGS.distance_max}
  result = evaluate_task(controller, FLAGS.task, FLAGS.episodes, FLAGS.seed, **task_kwargs)
  summary = {k: v for k, v in result.items() if k != "episodes_detail"}
  if "jump_footprint" in summary:
    footprint = summary.pop("jump_footprint")
    summary["widest_clearable_hole_m"] = footprint["widest_clearable_hole_m"]
  print(json.dumps(summary, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
