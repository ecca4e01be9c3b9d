"""Running a planner-driven Composer task with the unified controller, for many seeds.

The library half of `python -m tmt_dmc.tasks.evaluate` (which only adds flags), shared by
the demo: a registered task with a planner (`tmt_dmc.tasks.registry`), and the success
rate of its episodes, one seed each.
"""

import numpy as np
from dm_control.rl.control import PhysicsError

from tmt_dmc import utils
from tmt_dmc.progress import bar as progress_bar
from tmt_dmc.tasks import planners, registry
from tmt_dmc.unified import ComposerRunner


def planned_task(name):
  """The registry entry of task `name`, which must have a planner to drive it."""
  entry = registry.get(name)
  if entry.planner is None:
    raise ValueError(
      f"task {name!r} has no planner to drive it; tasks with one: "
      f"{', '.join(registry.names(with_planner=True))}"
    )
  return entry


def evaluate_task(controller, task, episodes, seed, progress=True, label=None, **task_kwargs):
  """Success rate and mean time of `task` over seeds seed .. seed + episodes - 1.

  label: the progress bar's stage (default: the task's name).
  task_kwargs: the task's options (`registry.options_from_flags`, say); the task's
  vocabulary is the controller's unless given. An episode whose physics diverges
  (MuJoCo's `PhysicsError`) is a failure, counted in `diverged`, and the evaluation goes on.
  """
  entry = planned_task(task)
  utils.check_count("episodes", episodes)
  utils.check_count("seed", seed, minimum=0)
  rows = []
  task_kwargs.setdefault("vocabulary", tuple(controller.templates))
  counts = f"episodes (seeds {seed}-{seed + episodes - 1})"
  for episode in progress_bar(range(episodes), label or task, counts, disable=not progress):
    env = entry.load(random_state=seed + episode, **task_kwargs)
    runner = ComposerRunner(env)
    planner = entry.planner(controller, runner)
    try:
      rows.append(planners.run_episode(env, controller, planner)["metrics"])
    except PhysicsError as error:
      failed = {"success": False, "fallen": False, "time_s": env.task.time_s}
      rows.append({**failed, "transitions": list(env.task.transitions), "diverged": str(error)})
    env.close()
  times = [row["time_s"] for row in rows if row["success"]]
  return {
    "task": task,
    **{k: v for k, v in task_kwargs.items() if k != "vocabulary"},
    "episodes": episodes,
    "seed": seed,
    "success_rate": float(np.mean([row["success"] for row in rows])),
    "diverged": sum("diverged" in row for row in rows),
    "mean_time_s": float(np.mean(times)) if times else None,
    **planner.evaluation_summary(),
    "episodes_detail": rows,
  }
