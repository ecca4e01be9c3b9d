"""What every task planner shares: the interface `run_episode` drives, and the episode."""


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


def run_episode(env, controller, planner, render=None):
  """Plays one episode of a planner-driven task; returns its metrics and timeline.

  render: optional (height, width, camera) to also return labelled frames.
  """
  from tmt_dmc import render as render_lib

  time_step = env.reset()
  planner.reset()
  controller.clear_requests()
  timeline = {"time": [], "motion": [], "phase": [], "x": []}
  frames = []
  physics, task = env.physics, env.task
  while not time_step.last():
    planner.step(physics)
    time_step = env.step(controller.act(planner.runner)[0])
    timeline["time"].append(float(physics.data.time))
    timeline["motion"].append(task.motion.name)
    timeline["phase"].append(float(task.phase))
    timeline["x"].append(task.torso_x(physics))
    if render is not None:
      height, width, camera = render
      frame = physics.render(height, width, camera_id=camera)
      frames.append(
        render_lib.label(
          frame, f"{task.motion.name}  t={physics.data.time:.2f}s  phase {task.phase:.2f}"
        )
      )
  return {"metrics": task.metrics(physics), "timeline": timeline, "frames": frames}
