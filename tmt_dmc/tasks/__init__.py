"""Composer tasks, loaded by name like `dm_control.suite` tasks.

env = tmt_dmc.tasks.load("hole_jump", random_state=0, hole_width=0.645)
env = tmt_dmc.tasks.load("imitation_trot", random_state=0)

Each task is one entry of the registry (`tmt_dmc.tasks.registry`): its factory, default
vocabulary, planner and command-line options. A new task registers itself with
`tmt_dmc.tasks.register(...)` (docs/tasks.md); `names()` (and `ALL_TASKS`) lists them.
"""

# The built-in tasks register themselves when their modules are imported.
from tmt_dmc.tasks import goal_reach, hole_jump, imitation  # noqa: F401
from tmt_dmc.tasks.registry import (
  Option,
  TaskEntry,
  check_options,
  define_flags,
  get,
  load,
  names,
  options_from_flags,
  register,
)

__all__ = [
  "ALL_TASKS",
  "Option",
  "TaskEntry",
  "check_options",
  "define_flags",
  "get",
  "load",
  "names",
  "options_from_flags",
  "register",
]


def __getattr__(name):
  # `ALL_TASKS` follows the registry, so that it lists tasks registered after import too.
  if name == "ALL_TASKS":
    return names()
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
