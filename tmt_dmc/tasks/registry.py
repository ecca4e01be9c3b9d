"""The task registry: one entry per task, as `dm_control.suite`'s tasks or Playground's
`register_environment`: its factory, the vocabulary of the controller that plays it, its
planner and the options offered on the command line.

    @tmt_dmc.tasks.register(
      "dash", vocabulary=("trot", "canter"), planner=DashPlanner, options=("distance",)
    )
    def dash(random_state=None, environment_kwargs=None, *, distance=2.0, vocabulary=...):
      ...  # its docstring's `Args:` says "distance: how far to run, m."

An option's default and help are read off the factory's signature and the `Args:` section
of its docstring, so they are written once. `tasks.load`, `tasks.evaluate`, the demo and
`episodes.evaluate_task` look tasks up here; a second registration of a name replaces
the first.
"""

import dataclasses
import inspect
import re
import sys
from collections.abc import Callable

from absl import flags

# The option types a flag can carry, and the absl definer of each.
_DEFINERS = {
  bool: flags.DEFINE_bool,
  int: flags.DEFINE_integer,
  float: flags.DEFINE_float,
  str: flags.DEFINE_string,
}


@dataclasses.dataclass(frozen=True)
class Option:
  """A keyword argument of a task's factory offered as a command-line flag."""

  name: str
  default: object  # the factory's default: a bool, int, float or str
  help: str  # its line in the factory's docstring


@dataclasses.dataclass(frozen=True)
class TaskEntry:
  """One registered task.

  name: what `tasks.load(name)` and `--task=name` take.
  factory: `factory(random_state=None, environment_kwargs=None, **options)` returns the
    task's `composer.Environment`.
  vocabulary: the motions of the unified controller that plays the task by default (the
    shipped templates and the tensor of that vocabulary, `unified.make_controller`).
  planner: `planner(controller, runner)` returns the task's `planners.Planner`; None for
    tasks without one (the imitation tasks), which `tasks.evaluate` and the demo refuse.
  options: the factory's keyword arguments offered as flags.
  """

  name: str
  factory: Callable
  vocabulary: tuple = ()
  planner: Callable = None
  options: tuple = ()

  def load(self, random_state=None, environment_kwargs=None, **task_kwargs):
    """The task's `composer.Environment`."""
    return self.factory(
      random_state=random_state, environment_kwargs=environment_kwargs, **task_kwargs
    )


_TASKS = {}


def register(name, factory=None, *, vocabulary=(), planner=None, options=()):
  """Registers task `name`; with no `factory`, a decorator that registers the function it
  decorates (and returns it unchanged).

  vocabulary: the motions of the controller that plays it by default.
  planner: `planner(controller, runner)`, the task's planner; a task with a planner is
    played by `tasks.evaluate` and the demo, and its factory takes `vocabulary` (the
    controller's motions, the ones the walker can switch between).
  options: names of the factory's keyword arguments to offer as flags; each needs a
    default (bool, int, float or str) and a line under `Args:` in the factory's docstring.
  """
  if factory is None:

    def decorator(function):
      register(name, function, vocabulary=vocabulary, planner=planner, options=options)
      return function

    return decorator
  if not isinstance(name, str) or not name:
    raise ValueError(f"a task's name is a non-empty string; got {name!r}")
  if not callable(factory):
    raise TypeError(f"task {name!r}: the factory must be callable; got {factory!r}")
  if planner is not None and not _accepts(factory, "vocabulary"):
    raise TypeError(
      f"task {name!r} has a planner, so its factory must take a `vocabulary` keyword (the "
      "controller's motions)"
    )
  entry = TaskEntry(name, factory, tuple(vocabulary), planner, _options_of(factory, options))
  _TASKS[name] = entry
  return entry


def get(name):
  """The `TaskEntry` of task `name` (`imitation_<motion>` for any registered motion)."""
  if name not in _TASKS and isinstance(name, str) and name.startswith("imitation_"):
    from tmt_dmc.tasks import imitation  # noqa: PLC0415 - imitation imports this module

    try:
      imitation.imitation_task_for(name.removeprefix("imitation_"))
    except ValueError:
      pass  # not a registered motion either: the error below lists the tasks
  if name not in _TASKS:
    raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(names())}")
  return _TASKS[name]


def names(with_planner=False):
  """The registered tasks' names, sorted; `with_planner`: only those with a planner."""
  return tuple(sorted(n for n, e in _TASKS.items() if e.planner is not None or not with_planner))


def load(name, random_state=None, environment_kwargs=None, **task_kwargs):
  """Builds the `composer.Environment` of task `name` (one of `names()`)."""
  return get(name).load(random_state, environment_kwargs, **task_kwargs)


def define_flags(flag_values=flags.FLAGS):
  """Defines one flag per option name of the registered tasks (each once: a name that is
  already a flag is left as it is), its help naming the tasks that take it. The flags
  belong to the calling module, so that its `--help` lists them."""
  caller = sys._getframe(1).f_globals.get("__name__", "")
  module_name = sys.argv[0] if caller == "__main__" else caller
  uses = {}
  for task in names():
    for option in _TASKS[task].options:
      uses.setdefault(option.name, []).append((task, option))
  for name, taken in uses.items():
    if name in flag_values:
      continue
    kinds = {type(option.default) for _, option in taken}
    if len(kinds) > 1:
      raise TypeError(
        f"option {name!r} has defaults of different types in tasks "
        f"{', '.join(task for task, _ in taken)}: one flag cannot carry them"
      )
    first = taken[0][1]
    text = "; ".join(
      f"{task}: {option.help}"
      + ("" if option.default == first.default else f" (default {option.default})")
      for task, option in taken
    )
    definer = _DEFINERS[kinds.pop()]
    definer(name, first.default, text, flag_values=flag_values, module_name=module_name)


def options_from_flags(entry, flag_values=flags.FLAGS):
  """{option: value} of `entry`'s options: the flag's value where one was given, else the
  task's own default (also where no flag of that name is defined)."""
  values = {}
  for option in entry.options:
    flag = flag_values[option.name] if option.name in flag_values else None
    given = flag is not None and not flag.using_default_value
    values[option.name] = flag.value if given else option.default
  return values


def check_options(entry, options, vocabulary=None):
  """Builds `entry`'s task once with `options` (and `vocabulary`) and closes it, so that
  the task's own checks of its options run before any work. Raises ValueError naming the
  task and each option as its flag (`--hole_width`), for a command line to report."""
  given = dict(options) if vocabulary is None else {**options, "vocabulary": vocabulary}
  try:
    entry.load(random_state=0, **given).close()
  except (ValueError, TypeError) as error:
    message = str(error)
    for option in entry.options:  # the task names its arguments; the user typed flags
      message = re.sub(rf"(?<![\w-]){re.escape(option.name)}(?!\w)", f"--{option.name}", message)
    raise ValueError(f"--task={entry.name}: {message}") from error


def _accepts(function, keyword):
  parameters = inspect.signature(function).parameters
  return keyword in parameters or any(p.kind is p.VAR_KEYWORD for p in parameters.values())


def _options_of(factory, option_names):
  """The `Option`s `option_names` of `factory`, from its signature and docstring."""
  if isinstance(option_names, str):
    raise TypeError(f"options is a sequence of names; got the string {option_names!r}")
  label = getattr(factory, "__name__", repr(factory))
  parameters = inspect.signature(factory).parameters
  helps = argument_docs(inspect.getdoc(factory) or "")
  options = []
  for name in option_names:
    parameter = parameters.get(name)
    if parameter is None or parameter.default is inspect.Parameter.empty:
      raise ValueError(f"option {name!r} must be a keyword argument of {label} with a default")
    if type(parameter.default) not in _DEFINERS:
      raise TypeError(
        f"option {name!r} of {label}: a flag's default is a bool, int, float or str; "
        f"got {parameter.default!r}"
      )
    if name not in helps:
      raise ValueError(f"option {name!r}: describe it under `Args:` in {label}'s docstring")
    options.append(Option(name, parameter.default, helps[name]))
  return tuple(options)


def argument_docs(docstring):
  """{argument: its description} from the `Args:` section of a Google-style docstring
  (`name: text`, continued on lines indented further; `a, b: text` describes both)."""
  lines = inspect.cleandoc(docstring).splitlines()
  starts = [k for k, line in enumerate(lines) if line.strip() == "Args:"]
  if not starts:
    return {}
  section = _indent(lines[starts[0]])
  docs, current, entry_indent = {}, [], None
  for line in lines[starts[0] + 1 :]:
    if not line.strip():
      continue
    depth = _indent(line)
    if depth <= section:
      break
    entry_indent = depth if entry_indent is None else entry_indent
    match = re.fullmatch(r"(\**\w+(?:, \**\w+)*): ?(.*)", line.strip())
    if depth == entry_indent and match:
      current = [n.lstrip("*") for n in match.group(1).split(", ")]
      for name in current:
        docs[name] = match.group(2)
    else:
      for name in current:
        docs[name] = f"{docs[name]} {line.strip()}".strip()
  return docs


def _indent(line):
  return len(line) - len(line.lstrip())
