"""The unified controller driving the walker in `dm_control.viewer`, by keys or by planner.

    python -m tmt_dmc.viewer --task=hole_jump
    python -m tmt_dmc.viewer --task=goal_reach --controller=out/controller.tmtc

Keys (beside the viewer's own: space pauses, backspace restarts, F1 help): 1-9 request
each motion of the vocabulary (in its order), W/S raise and lower the speed directive,
A/D turn left and right, P switches the task's planner on and off (a key request switches
it off). The overlay shows the active motion and its phase, the directive, a pending switch
with its source phase φ* and destination phase ω*, and the last transition and how it went.

`Session` is all of that without a window (what the tests drive); `launch` opens it.
"""

import numpy as np
from absl import app, flags

from tmt_dmc import tasks
from tmt_dmc.sim.env import directive_range
from tmt_dmc.tasks.planners import jump_footprint

FLAGS = flags.FLAGS


def define_flags():
  """The command's flags (defined when it runs, so that importing the module defines none)."""
  flags.DEFINE_string("task", "hole_jump", f"The task to open ({', '.join(tasks.names())}).")
  flags.DEFINE_list("vocab", None, "Motions of the controller (default: the task's).")
  flags.DEFINE_string("controller", None, "A saved unified controller (UnifiedController.save).")
  flags.DEFINE_integer("seed", 0, "Seed of the task's episodes.")
  flags.DEFINE_bool("planner", True, "Start with the task's planner on (where it has one).")
  flags.DEFINE_string("camera", "walker/side", "Camera to look through ('' for the free one).")
  flags.DEFINE_integer("width", 1024, "Window width.")
  flags.DEFINE_integer("height", 768, "Window height.")
  flags.DEFINE_string(
    "screenshot", None, "Run unpaused for --frames frames, save the window's image here and quit."
  )
  flags.DEFINE_integer("frames", 60, "--screenshot: frames to show before the image is taken.")
  flags.DEFINE_string("cache_dir", jump_footprint.DEFAULT_CACHE_DIR, jump_footprint.CACHE_DIR_HELP)
  tasks.define_flags()


# Directive steps of the W/S and A/D keys.
SPEED_STEP = 0.1  # m/s
TURN_STEP = 0.1  # rad/s
MOTION_KEYS = 9  # keys 1-9


class Session:
  """A task, a unified controller and (where the task has one) its planner, steered by the
  viewer's keys: `policy(time_step)` for `dm_control.viewer`, and the overlay's text.

  task: a registered task name. vocabulary: the controller's motions (default: the task's).
  controller: a `UnifiedController` (default: `make_controller(vocabulary)`; for a single
  motion, e.g. an imitation task, one of its template alone).
  """

  def __init__(self, task, controller=None, vocabulary=None, seed=0, planner=True, **options):
    from tmt_dmc.unified import ComposerRunner, make_controller

    self.entry = tasks.get(task)
    vocabulary = tuple(vocabulary or self.entry.vocabulary)
    if controller is None:
      controller = make_controller(vocabulary) if len(vocabulary) > 1 else _single(vocabulary)
    self.controller = controller
    if vocabulary != tuple(self.entry.vocabulary):  # the imitation tasks take none
      options["vocabulary"] = vocabulary
    self.env = self.entry.load(random_state=seed, **options)
    self.runner = ComposerRunner(self.env)
    self.names = self.runner.names
    missing = [name for name in self.names if name not in self.controller.templates]
    if missing:
      raise ValueError(f"the controller has no template for the task's motions {missing}")
    if self.entry.planner is None:
      self.planner = None
    else:
      self.planner = self.entry.planner(self.controller, self.runner)
    self.planner_on = bool(planner) and self.planner is not None
    self.message = ""

  # ---- the viewer's policy ------------------------------------------------------------

  def __call__(self, time_step):
    """The action for `time_step`, as `planners.run_episode` plays it: a new episode resets
    the planner, and the planner (if on) steps before the controller acts."""
    if time_step.first() and self.planner is not None:
      self.planner.reset()
    if time_step.first() and not self.planner_on:
      # By hand, the walker starts at its motion's nominal speed (a task may start it at
      # rest, for its planner to set the pace): never outside the motion's range.
      motion = self.runner.task.motion
      self.runner.directive[0] = np.clip([motion.speed, 0.0], *directive_range(motion))
    if self.planner_on:
      self.planner.step(self.env.physics)
    return np.asarray(self.controller.act(self.runner)[0])

  def reset(self):
    """Drops every request: the viewer calls it on a restart, before the new episode (keys
    pressed after it, before the episode's first step, still count)."""
    self.controller.clear_requests()
    self.message = "restarted"

  # ---- keys ---------------------------------------------------------------------------

  def request(self, motion):
    """Asks for `motion` at its nominal speed and the current turn; the planner stops."""
    if self.planner_on:
      self.planner_on = False
    reference = self.env.task.motions[self.names.index(motion)]
    turn = float(self.runner.directive[0, 1]) if reference.speed > 0.0 else 0.0
    directive = np.clip([reference.speed, turn], *directive_range(reference))
    self.controller.request(self.runner, 0, motion, directive)
    self.message = f"requested {motion}"

  def change_directive(self, speed=0.0, turn=0.0):
    """Adds `speed` (m/s) and `turn` (rad/s) to the directive, within the active motion's
    range (and to a pending switch's)."""
    motion = self.env.task.motion
    low, high = directive_range(motion)
    directive = np.clip(self.runner.directive[0] + [speed, turn], low, high)
    self.runner.directive[0] = directive
    pending = self.controller.pending.get(0)
    if pending is not None:
      destination = self.env.task.motions[pending.destination]
      pending.directive = np.clip(pending.directive + [speed, turn], *directive_range(destination))
    self.message = f"directive {directive[0]:.2f} m/s, {directive[1]:+.2f} rad/s"

  def toggle_planner(self):
    if self.planner is None:
      self.message = f"{self.entry.name} has no planner"
      return
    self.planner_on = not self.planner_on
    if self.planner_on:
      self.controller.clear_requests()
      self.planner.reset()
    self.message = f"planner {'on' if self.planner_on else 'off'}"

  def bindings(self):
    """(key code, callable, label) of every key the session adds to the viewer's."""
    from dm_control.viewer import user_input as keys

    found = []
    for k, name in enumerate(self.names[:MOTION_KEYS]):
      found.append((keys.KEY_1 + k, lambda name=name: self.request(name), f"{k + 1}: {name}"))
    found += [
      (keys.KEY_W, lambda: self.change_directive(speed=SPEED_STEP), "W: faster"),
      (keys.KEY_S, lambda: self.change_directive(speed=-SPEED_STEP), "S: slower"),
      (keys.KEY_A, lambda: self.change_directive(turn=TURN_STEP), "A: turn left"),
      (keys.KEY_D, lambda: self.change_directive(turn=-TURN_STEP), "D: turn right"),
      (keys.KEY_P, self.toggle_planner, "P: planner on/off"),
    ]
    return found

  # ---- the overlay --------------------------------------------------------------------

  def get_columns(self):
    """(label, text) rows of the overlay (dm_control's `ColumnTextModel`)."""
    task, status = self.env.task, self.controller.status(self.runner)
    speed, turn = self.runner.directive[0]
    rows = [
      ("Task", self.entry.name),
      ("Motion", f"{status['active']}  phase {status['phase']:.2f}"),
      ("Directive", f"{speed:.2f} m/s  {turn:+.2f} rad/s"),
      ("Pending", self._pending_text(status["pending"])),
      ("Last switch", self._last_switch_text()),
      ("Planner", "none" if self.planner is None else ("on" if self.planner_on else "off")),
      ("Motion keys", "  ".join(f"{k + 1} {name}" for k, name in enumerate(self.names[:9]))),
      ("Keys", "W/S speed  A/D turn  P planner"),
    ]
    if task.fallen:
      rows.append(("Walker", "fell (backspace restarts)"))
    if self.message:
      rows.append(("", self.message))
    return rows

  def _pending_text(self, pending):
    if pending is None:
      return "none"
    steps = max(0, int(pending["in_steps"]))
    source = int(self.runner.active[0])
    phi = self.runner.phase[0] + steps * self.runner.control_timestep / self.runner.periods[source]
    return (
      f"{pending['destination']} in {steps} steps  "
      f"phi* {phi % 1.0:.2f}  omega* {pending['destination_phase']:.2f}"
    )

  def _last_switch_text(self):
    if not self.controller.switches:
      return "none"
    step, _, source, destination, phi, omega = self.controller.switches[-1]
    seconds = (self.controller.steps - step) * self.runner.control_timestep
    outcome = "fell" if self.env.task.fallen else f"upright {seconds:.1f} s on"
    return f"{self.names[source]}->{self.names[destination]}  {phi:.2f}->{omega:.2f}  {outcome}"


def _single(vocabulary):
  """A controller of one motion (an imitation task): nothing to switch to, so no tensor."""
  from tmt_dmc import templates
  from tmt_dmc.unified import UnifiedController, UnifiedOptions

  loaded = {name: templates.load(name) for name in vocabulary}
  return UnifiedController(loaded, None, UnifiedOptions(selection="random"))


class Overlay:
  """The session's rows as a dm_control `ColumnTextModel`."""

  def __init__(self, session):
    self.session = session

  def get_columns(self):
    return self.session.get_columns()


def application(session, width=1024, height=768, camera="walker/side"):
  """A `dm_control.viewer.application.Application` with the session's keys and overlay,
  looking through `camera` (a camera name of the task's model; None: the free camera).
  It opens a window: this needs a display."""
  from dm_control.viewer import application as viewer_application
  from dm_control.viewer import views

  viewer = viewer_application.Application(
    title=f"tmt_dmc: {session.entry.name}", width=width, height=height
  )
  for key, action, _ in session.bindings():
    viewer._input_map.bind(action, key)
  viewer._viewer_layout.add(views.ColumnTextView(Overlay(session)), views.PanelLocation.TOP_LEFT)
  if camera is not None:
    camera_id = session.env.physics.model.name2id(camera, "camera")
    if camera_id < 0:
      raise ValueError(f"the task's model has no camera {camera!r}")
    reload = viewer._perform_deferred_reload

    def reload_through_camera(params):
      # Each (re)load builds a new camera selector: select the walker's camera again.
      reload(params)
      viewer._viewer._camera_select._camera_idx = camera_id
      viewer._viewer._camera_select._commit_selection()

    viewer._perform_deferred_reload = reload_through_camera
  return viewer


def take_screenshot(viewer, path, frames):
  """Makes `viewer` run unpaused for `frames` frames, then write the last one to `path` and
  return from `launch` (for a check of the viewer under a virtual display)."""
  from tmt_dmc import render

  if viewer._pause_subject.value:
    viewer._pause_subject.toggle()
  window = viewer._window

  def event_loop(tick_func):
    shown = []

    def tick():
      shown[:] = [tick_func()]
      return shown[0]

    for _ in range(frames):
      window.update(tick)
    render.save_image(path, np.asarray(shown[0]))

  window.event_loop = event_loop


def main(argv):
  del argv
  try:
    entry = tasks.get(FLAGS.task)
  except ValueError as error:
    raise app.UsageError(f"--task: {error}") from error
  vocabulary = tuple(FLAGS.vocab or entry.vocabulary)
  jump_footprint.use_cache_dir(FLAGS.cache_dir or None)
  controller = None
  if FLAGS.controller:
    from tmt_dmc import artifact

    controller = artifact.load_from_flag(FLAGS.controller, vocabulary)
  try:
    session = Session(
      FLAGS.task,
      controller,
      vocabulary,
      seed=FLAGS.seed,
      planner=FLAGS.planner,
      **tasks.options_from_flags(entry),
    )
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(str(error)) from error
  try:
    viewer = application(session, FLAGS.width, FLAGS.height, FLAGS.camera or None)
  except ValueError as error:
    raise app.UsageError(f"--camera: {error}") from error
  if FLAGS.screenshot:
    take_screenshot(viewer, FLAGS.screenshot, FLAGS.frames)
  viewer.launch(session.env, policy=session)


if __name__ == "__main__":
  define_flags()
  app.run(main)
