"""Running a planner-driven Composer task with the unified controller, for many seeds.

The library half of `python -m tmt_dmc.tasks.evaluate` (which only adds flags), shared by
the demo: the shipped controller for a task's vocabulary, its planner, and the success
rate of episodes one seed each.
"""

import dataclasses

import numpy as np
from dm_control.rl.control import PhysicsError
from tqdm import tqdm

from tmt_dmc import planners, tasks, templates, utils
from tmt_dmc.tensor import storage
from tmt_dmc.unified import ComposerRunner, UnifiedController

VOCABULARIES = {
  "hole_jump": ("trot", "canter", "jump"),
  "goal_reach": ("trot", "canter", "stand", "sit"),
}
VOCABULARY = VOCABULARIES["hole_jump"]


def make_controller(vocabulary=VOCABULARY, tensor_path=None, **options):
  """A `UnifiedController` over the shipped templates of `vocabulary` and their tensor
  (`tensor_path`, or the shipped one), checked against the templates' hashes; `options`
  go to `UnifiedController` (e.g. `route=True, speed_ramp=1.0`)."""
  loaded = {name: templates.load(name) for name in vocabulary}
  return UnifiedController(loaded, storage.load_for(loaded, tensor_path), **options)


def make_planner(task, controller, runner):
  if task == "hole_jump":
    return planners.HoleJumpPlanner(controller, runner)
  far = "canter" if "canter" in controller.templates else "trot"
  return planners.GoalReachPlanner(controller, runner, far_motion=far)


def footprint_summary(footprint, min_alive):
  """A measured jump footprint (`planners.JumpFootprint`) as JSON, with its widest gap
  (feet off to feet down) from a run phase that survives `min_alive`."""
  usable = np.nan_to_num(footprint.alive) >= min_alive
  gaps = np.where(usable, np.nan_to_num(footprint.gap, nan=-np.inf), -np.inf)
  return {
    "widest_gap_m": float(gaps.max()) if np.isfinite(gaps.max()) else None,
    "usable_run_phases": int(usable.sum()),
    "cells": footprint.cells,
    "alive": np.round(footprint.alive, 3).tolist(),
    "takeoff_m": np.round(footprint.takeoff, 3).tolist(),
    "landing_m": np.round(footprint.landing, 3).tolist(),
    "gap_m": np.round(footprint.gap, 3).tolist(),
    "run_speed": footprint.run_speed,
    "switch_speed": round(footprint.switch_speed, 3),
    "jump_speed": footprint.jump_speed,
    "flight": footprint.flight,
  }


def plans_summary(planner):
  """The hole-jump planner's jump plans as JSON: per plan the widest hole it clears and
  its footprints, one per measured run speed."""
  rows = []
  for plan in planner.plans:
    widest = planner.widest_hole(plan)
    rows.append(
      {
        "jump_speed": plan.jump_speed,
        "flight": plan.flight,
        "widest_clearable_hole_m": round(widest, 3) if np.isfinite(widest) else None,
        "footprints": [footprint_summary(f, planner.min_alive) for f in planner.footprints(plan)],
      }
    )
  return rows


def evaluate_task(controller, task, episodes, seed, progress=True, **task_kwargs):
  """Success rate and mean time of `task` over seeds seed .. seed + episodes - 1.

  An episode whose physics diverges (MuJoCo's `PhysicsError`) is a failure, counted in
  `diverged`, and the evaluation goes on.
  """
  utils.check_count("episodes", episodes)
  utils.check_count("seed", seed, minimum=0)
  rows = []
  if task == "goal_reach":
    task_kwargs.setdefault("vocabulary", tuple(controller.templates))
  for episode in tqdm(range(episodes), desc=task, disable=not progress):
    env = tasks.load(task, random_state=seed + episode, **task_kwargs)
    runner = ComposerRunner(env)
    planner = make_planner(task, controller, runner)
    try:
      rows.append(planners.run_episode(env, controller, planner)["metrics"])
    except PhysicsError as error:
      failed = {"success": False, "fallen": False, "time_s": env.task.time_s}
      rows.append({**failed, "transitions": list(env.task.transitions), "diverged": str(error)})
    env.close()
  times = [row["time_s"] for row in rows if row["success"]]
  extra = {}
  if task == "hole_jump":
    plans = plans_summary(planner)
    extra["widest_clearable_hole_m"] = max(
      (p["widest_clearable_hole_m"] for p in plans if p["widest_clearable_hole_m"] is not None),
      default=None,
    )
    extra["plan"] = dataclasses.asdict(planner.chosen_plans[0]) if planner.chosen_plans else None
    extra["jump_plans"] = plans
  return {
    "task": task,
    **{k: v for k, v in task_kwargs.items() if k != "vocabulary"},
    "episodes": episodes,
    "seed": seed,
    "success_rate": float(np.mean([row["success"] for row in rows])),
    "diverged": sum("diverged" in row for row in rows),
    "mean_time_s": float(np.mean(times)) if times else None,
    **extra,
    "episodes_detail": rows,
  }
