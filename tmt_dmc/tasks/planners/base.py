"""What every task planner shares: the interface `run_episode` drives, and the episode."""

import numpy as np

from tmt_dmc.progress import bar as progress_bar


class Planner:
  """A task's planner: it sends motion requests and directives to a `UnifiedController`
  that drives `runner` (a `ComposerRunner` of the task's environment).

  `run_episode` calls `reset()` at the start of each episode and `step(physics)` once per
  control step, before `controller.act`. `episode_summary()` and `evaluation_summary()`
  add the planner's own facts to the outcome JSON of the demo and of `tasks.evaluate`.
  """

  def __init__(self, controller, runner):
    self.controller = controller
    self.runner = runner
    self.reset()

  def reset(self):
    self.state = "start"
    self.log = []  # (controller step, motion requested)

  def step(self, physics):
    raise NotImplementedError(f"{type(self).__name__} must define step(physics)")

  def episode_summary(self):
    """JSON-ready facts of the episode just played (the demo's outcome); none by default."""
    return {}

  def evaluation_summary(self):
    """JSON-ready facts for `tasks.evaluate`'s result, after its episodes (this planner
    played the last one); none by default."""
    return {}


def run_episode(env, controller, planner, render=None, fps=None, progress=None):
  """Plays one episode of a planner-driven task; returns its metrics and timeline.

  render: optional (height, width, camera) to also return labelled frames: one per control
  step, or with `fps` one every 1/fps s of simulated time (a frame repeated where fps is
  above the control rate), so that a video at `fps` plays in real time. progress: a label
  for a bar of simulated seconds up to the task's time limit (None: no bar).
  """
  time_step = env.reset()
  planner.reset()
  controller.clear_requests()
  timeline = {"time": [], "motion": [], "phase": [], "x": []}
  frames = []
  physics, task = env.physics, env.task
  limit = float(getattr(env, "_time_limit", np.inf))  # composer.Environment keeps it private
  limit = limit if np.isfinite(limit) else None
  counts = f"simulated s (stops at the {limit:g} s limit, a success or a fall)" if limit else "s"
  bar = progress_bar(None, progress, counts, total=limit, disable=progress is None)
  next_frame = 0.0
  while not time_step.last():
    planner.step(physics)
    time_step = env.step(controller.act(planner.runner)[0])
    now = float(physics.data.time)
    timeline["time"].append(now)
    timeline["motion"].append(task.motion.name)
    timeline["phase"].append(float(task.phase))
    timeline["x"].append(task.torso_x(physics))
    bar.update(round(now - bar.n, 6))
    if render is not None:
      if fps is None:
        frames.append(_frame(physics, task, render))
        continue
      # The frames due by now; a small tolerance, as the simulated time is a float sum.
      while next_frame <= now + 1e-9:
        frames.append(_frame(physics, task, render))
        next_frame = len(frames) / fps
  bar.close()
  return {"metrics": task.metrics(physics), "timeline": timeline, "frames": frames}


def _frame(physics, task, render):
  """The labelled frame of the task now; render: (height, width, camera)."""
  from tmt_dmc import render as render_lib

  height, width, camera = render
  frame = physics.render(height, width, camera_id=camera)
  text = f"{task.motion.name}  t={physics.data.time:.2f}s  phase {task.phase:.2f}"
  return render_lib.label(frame, text)
