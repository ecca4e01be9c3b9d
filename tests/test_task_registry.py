"""The task registry: built-in entries, options as flags, and a new task registered from the
docs and evaluated through `episodes.evaluate_task`, the path of `tasks.evaluate`."""

import inspect
import pathlib
import re

import pytest
from absl import flags

from tmt_dmc import tasks
from tmt_dmc.tasks import episodes, planners, registry
from tmt_dmc.tasks.hole_jump import HOLE_WIDTH, HoleCorridor, HoleJump, hole_jump

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs" / "tasks.md"


@pytest.fixture
def restored_registry():
  """Tasks a test registers are gone after it."""
  saved = dict(registry._TASKS)
  yield
  registry._TASKS.clear()
  registry._TASKS.update(saved)


def _new_flags(*argv):
  values = flags.FlagValues()
  tasks.define_flags(values)
  values(["prog", *argv])
  return values


def test_builtin_tasks_are_entries_with_planners_vocabularies_and_options():
  jump, reach = tasks.get("hole_jump"), tasks.get("goal_reach")
  assert jump.vocabulary == ("trot", "canter", "jump")
  assert reach.vocabulary == ("trot", "canter", "stand", "sit")
  assert [o.name for o in jump.options] == ["hole_width", "holes", "run_up", "platform_length"]
  assert [o.name for o in reach.options] == ["distance_min", "distance_max"]
  assert jump.planner is planners.HoleJumpPlanner
  assert tasks.get("imitation_trot").planner is None
  # Other tests (the docs' example) may have registered tasks of their own.
  assert {"hole_jump", "goal_reach"} <= set(tasks.names(with_planner=True))
  assert tasks.ALL_TASKS == tasks.names() and "imitation_sit" in tasks.ALL_TASKS
  with pytest.raises(ValueError, match="no planner to drive it; tasks with one: .*goal_reach"):
    episodes.planned_task("imitation_trot")
  with pytest.raises(ValueError, match="unknown task 'hole_run'; valid tasks: .*hole_jump"):
    episodes.planned_task("hole_run")


def test_one_default_hole_width_everywhere():
  assert HOLE_WIDTH == 0.645
  for function in (hole_jump, HoleJump.__init__, HoleCorridor._build):
    assert inspect.signature(function).parameters["hole_width"].default == HOLE_WIDTH
  assert tasks.get("hole_jump").options[0].default == HOLE_WIDTH
  assert _new_flags()["hole_width"].default == HOLE_WIDTH  # tasks.evaluate's and the demo's
  env = tasks.load("hole_jump", random_state=0)
  ((start, end),) = env.task.arena.holes
  assert end - start == pytest.approx(HOLE_WIDTH)
  env.close()


def test_task_options_are_documented_keyword_arguments():
  for name in ("hole_jump", "goal_reach"):
    entry = tasks.get(name)
    parameters = inspect.signature(entry.factory).parameters
    docs = registry.argument_docs(entry.factory.__doc__)
    for option in entry.options:
      assert parameters[option.name].kind is inspect.Parameter.KEYWORD_ONLY
      assert option.help == docs[option.name] and len(option.help) > 10
  assert "the run-out after the last), m." in tasks.get("hole_jump").options[3].help


def test_options_come_from_flags_where_given_else_from_the_task(restored_registry):
  values = _new_flags("--holes=2", "--distance_max=6")
  assert tasks.options_from_flags(tasks.get("hole_jump"), values) == {
    "hole_width": HOLE_WIDTH,
    "holes": 2,
    "run_up": 6.0,
    "platform_length": 4.0,
  }
  assert tasks.options_from_flags(tasks.get("goal_reach"), values) == {
    "distance_min": 3.0,
    "distance_max": 6.0,
  }
  with pytest.raises(flags.IllegalFlagValueError):
    _new_flags("--holes=1.5")  # an integer option is an integer flag

  # A second task with an option of the same name keeps its own default when not given.
  def pits(random_state=None, environment_kwargs=None, *, holes=3):
    """Pits to walk round.

    Args:
      holes: how many pits.
    """

  tasks.register("pits", pits, options=("holes",))
  values = _new_flags()
  assert tasks.options_from_flags(tasks.get("pits"), values) == {"holes": 3}
  assert tasks.options_from_flags(tasks.get("hole_jump"), values)["holes"] == 1
  assert "pits: how many pits. (default 3)" in values["holes"].help


def test_bad_registrations_are_clear_errors(restored_registry):
  def task(random_state=None, environment_kwargs=None, *, width=1.0, shape=(1, 2), size=2.0):
    """A task.

    Args:
      width: how wide, m;
        continued here.
      shape, size: two at once.
    """

  assert registry.argument_docs(task.__doc__) == {
    "width": "how wide, m; continued here.",
    "shape": "two at once.",
    "size": "two at once.",
  }
  with pytest.raises(ValueError, match="'depth' must be a keyword argument of task"):
    tasks.register("bad", task, options=("depth",))
  with pytest.raises(TypeError, match="a flag's default is a bool, int, float or str"):
    tasks.register("bad", task, options=("shape",))
  with pytest.raises(TypeError, match="sequence of names"):
    tasks.register("bad", task, options="width")
  with pytest.raises(TypeError, match="must take a `vocabulary` keyword"):
    tasks.register("bad", task, planner=planners.GoalReachPlanner)

  def undocumented(random_state=None, environment_kwargs=None, *, width=1.0):
    pass

  with pytest.raises(ValueError, match="describe it under `Args:` in undocumented"):
    tasks.register("bad", undocumented, options=("width",))
  assert "bad" not in tasks.names()


def _docs_snippets():
  """The python blocks of docs/tasks.md's section on a new task."""
  text = DOCS.read_text()
  section = text[text.index("### A new task") :]
  section = section[: section.index("\n### ", 1)]
  return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_docs_new_task_registers_and_is_evaluated(restored_registry, capsys):
  register_snippet, evaluate_snippet = _docs_snippets()
  namespace = {}
  exec(compile(register_snippet, str(DOCS), "exec"), namespace)
  assert "dash" in tasks.ALL_TASKS and tasks.get("dash").planner is namespace["DashPlanner"]
  assert [(o.name, o.default) for o in tasks.get("dash").options] == [("distance", 3.0)]
  exec(compile(evaluate_snippet, str(DOCS), "exec"), namespace)
  result = namespace["result"]
  assert result["task"] == "dash" and result["distance"] == 3.0 and result["episodes"] == 2
  for episode in result["episodes_detail"]:
    # Trotted off, switched to the canter through the tensor, and arrived.
    assert [t[1:3] for t in episode["transitions"]] == [("trot", "canter")]
    assert episode["success"] and not episode["fallen"]
  assert result["success_rate"] == 1.0
  assert capsys.readouterr().out.startswith("1.0 ")
