"""Composer tasks, loaded by name like `dm_control.suite` tasks.

env = tmt_dmc.tasks.load("hole_jump", random_state=0, hole_width=0.6)
env = tmt_dmc.tasks.load("imitation_trot", random_state=0)
"""

import functools

from tmt_dmc import motions
from tmt_dmc.tasks import goal_reach as _goal_reach
from tmt_dmc.tasks import hole_jump as _hole_jump
from tmt_dmc.tasks import imitation as _imitation

_TASKS = {
  f"imitation_{name}": functools.partial(_imitation.imitation, name) for name in motions.MOTIONS
}
_TASKS["hole_jump"] = _hole_jump.hole_jump
_TASKS["goal_reach"] = _goal_reach.goal_reach
ALL_TASKS = tuple(sorted(_TASKS))


def load(name, random_state=None, environment_kwargs=None, **task_kwargs):
  """Builds the `composer.Environment` of task `name` (one of `ALL_TASKS`)."""
  if name not in _TASKS:
    raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(ALL_TASKS)}")
  return _TASKS[name](
    random_state=random_state, environment_kwargs=environment_kwargs, **task_kwargs
  )
