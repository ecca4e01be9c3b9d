"""Typed settings: dataclasses that document their fields, and absl flags derived from them.

A settings class is a dataclass with a default and a docstring under every field, as
CleanRL's `Args`:

    @dataclasses.dataclass(frozen=True)
    class EnvConfig:
      push_dv: float = 0.0
      \"\"\"Pushes: torso speed change in m/s (0: no pushes).\"\"\"

`define_flags(EnvConfig)` defines one absl flag per field (its name, type, default, and
the docstring as help); `from_flags(EnvConfig)` builds the value back from the parsed
flags; `to_dict` and `from_dict` write and read the flat dict a checkpoint stores. A
field whose type is itself a settings class is flattened: its fields are flags and dict
keys at the top level, with the outer class's default as theirs.

Field types: bool, int, float, str, `typing.Literal` of strings (an enum flag), tuples
`tuple[str, ...]` / `tuple[int, ...]` / `tuple[float, ...]` (a comma-separated list
flag), each optionally `| None`. Field metadata: `{"flag": "threads"}` names the flag
otherwise than the field, `{"flag": None}` keeps a field off the command line (e.g. one
that holds data, or that is recorded rather than chosen).
"""

import ast
import dataclasses
import functools
import inspect
import textwrap
import types
import typing

from absl import flags

_SCALARS = {bool: flags.DEFINE_bool, int: flags.DEFINE_integer, float: flags.DEFINE_float}


@dataclasses.dataclass(frozen=True)
class Setting:
  """One leaf field of a (possibly nested) settings class."""

  path: tuple  # attribute names from the outer class down to the field
  kind: object  # its annotation, `| None` removed
  optional: bool
  default: object
  doc: str
  flag: str | None  # the flag's name; None: no flag

  @property
  def name(self):
    return self.path[-1]


@functools.cache
def field_docs(cls):
  """{field name: docstring} of a dataclass, from the string under each field in its source
  (whitespace collapsed: one paragraph, as flag help)."""
  tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
  body = tree.body[0].body
  docs = {}
  for statement, following in zip(body, body[1:] + [None], strict=True):
    if (
      isinstance(statement, ast.AnnAssign)
      and isinstance(statement.target, ast.Name)
      and isinstance(following, ast.Expr)
      and isinstance(following.value, ast.Constant)
      and isinstance(following.value.value, str)
    ):
      docs[statement.target.id] = " ".join(following.value.value.split())  # one paragraph
  return docs


def _split_optional(annotation):
  """(annotation without None, whether None was allowed)."""
  if typing.get_origin(annotation) in (typing.Union, types.UnionType):
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if len(args) == 1:
      return args[0], True
  return annotation, False


def settings(cls, default=None):
  """Every leaf field of `cls` (nested settings classes flattened), in declaration order.

  Raises TypeError naming a field without a docstring, and ValueError on two fields of
  one name (the flat dict and the flags could not tell them apart).
  """
  default = cls() if default is None else default
  hints = typing.get_type_hints(cls)
  docs = field_docs(cls)
  out = []
  for field in dataclasses.fields(cls):
    value = getattr(default, field.name)
    if dataclasses.is_dataclass(hints[field.name]):
      out += [
        dataclasses.replace(leaf, path=(field.name, *leaf.path))
        for leaf in settings(hints[field.name], value)
      ]
      continue
    if field.name not in docs:
      raise TypeError(f"{cls.__name__}.{field.name} has no docstring (a string under it)")
    kind, optional = _split_optional(hints[field.name])
    flag = field.metadata.get("flag", field.name)
    out.append(Setting((field.name,), kind, optional, value, docs[field.name], flag))
  names = [leaf.name for leaf in out]
  repeated = sorted({name for name in names if names.count(name) > 1})
  if repeated:
    raise ValueError(f"{cls.__name__}: fields {repeated} appear more than once once flattened")
  return out


def _element_type(kind):
  """The element type of `tuple[X, ...]`, or None for any other type."""
  if typing.get_origin(kind) is tuple:
    args = typing.get_args(kind)
    if len(args) == 2 and args[1] is Ellipsis and args[0] in (str, int, float):
      return args[0]
  return None


def define_flags(cls, exclude=(), flag_values=flags.FLAGS):
  """Defines an absl flag for every field of `cls` that has one, except those in
  `exclude` (field names: a program that defines that flag itself)."""
  unknown = sorted(set(exclude) - {leaf.name for leaf in settings(cls)})
  if unknown:
    raise ValueError(f"define_flags({cls.__name__}): no fields {unknown} to exclude")
  for leaf in settings(cls):
    if leaf.flag is None or leaf.name in exclude:
      continue
    kind, default = leaf.kind, leaf.default
    if kind in _SCALARS or kind is str:
      define = flags.DEFINE_string if kind is str else _SCALARS[kind]
      define(leaf.flag, default, leaf.doc, flag_values=flag_values)
    elif typing.get_origin(kind) is typing.Literal:
      choices = list(typing.get_args(kind))
      flags.DEFINE_enum(leaf.flag, default, choices, leaf.doc, flag_values=flag_values)
    elif _element_type(kind) is not None:
      listed = None if default is None else [str(v) for v in default]
      flags.DEFINE_list(leaf.flag, listed, leaf.doc, flag_values=flag_values)
    else:
      raise TypeError(
        f"{cls.__name__}.{leaf.name}: no flag for type {kind!r}; give it metadata "
        '{"flag": None} or a bool, int, float, str, Literal or tuple type'
      )


def _from_flag(leaf, value):
  element = _element_type(leaf.kind)
  if element is None or value is None:
    return value
  try:
    return tuple(element(v) for v in value)
  except ValueError as error:
    raise flags.IllegalFlagValueError(
      f"--{leaf.flag}: expected comma-separated {element.__name__} values; got {value}"
    ) from error


def from_flags(cls, flag_values=flags.FLAGS, **overrides):
  """A `cls` from the parsed flags: every field whose flag is defined (by `define_flags`
  or by hand, under the same name) takes the flag's value, the others their defaults;
  `overrides` (field names) win over both."""
  values = {}
  for leaf in settings(cls):
    if leaf.flag is not None and leaf.flag in flag_values:
      values[leaf.name] = _from_flag(leaf, flag_values[leaf.flag].value)
  values.update(overrides)
  return replace(cls(), **values)


def _rebuild(cls, default, values):
  """`default` with the flat `values` put into the fields (nested classes included)."""
  hints = typing.get_type_hints(cls)
  changes = {}
  for field in dataclasses.fields(cls):
    current = getattr(default, field.name)
    if dataclasses.is_dataclass(hints[field.name]):
      changes[field.name] = _rebuild(hints[field.name], current, values)
    elif field.name in values:
      changes[field.name] = values[field.name]
  return dataclasses.replace(default, **changes)


def replace(value, **changes):
  """`dataclasses.replace` with flat field names: a nested class's fields are named as
  in the flat dict (`replace(ppo_config, push_dv=0.0)` changes `ppo_config.env`)."""
  cls = type(value)
  names = {leaf.name for leaf in settings(cls)}
  unknown = sorted(set(changes) - names)
  if unknown:
    raise TypeError(f"{cls.__name__} has no fields {unknown}")
  return _rebuild(cls, value, changes)


def to_dict(value):
  """The flat dict of `value`'s fields (nested classes flattened, tuples as lists)."""
  out = {}
  for leaf in settings(type(value)):
    item = value
    for name in leaf.path:
      item = getattr(item, name)
    out[leaf.name] = list(item) if isinstance(item, tuple) else item
  return out


def from_dict(cls, mapping, where="settings", legacy=None):
  """A `cls` from a flat dict such as `to_dict` writes (a checkpoint's `config`).

  Missing keys take the defaults; lists become tuples where the field is a tuple. Keys
  of `legacy` are renamed (to the field named by its value) or dropped (value None). Any
  other key that is not a field is a ValueError naming it and `where`.
  """
  legacy = legacy or {}
  leaves = {leaf.name: leaf for leaf in settings(cls)}
  values = {}
  for key, value in mapping.items():
    key = legacy.get(key, key)
    if key is None:
      continue
    values[key] = value
  unknown = sorted(set(values) - set(leaves))
  if unknown:
    raise ValueError(f"{where}: unknown {cls.__name__} keys {unknown}; known: {', '.join(leaves)}")
  for key, value in values.items():
    if _element_type(leaves[key].kind) is not None and isinstance(value, list):
      values[key] = tuple(value)
  return _rebuild(cls, cls(), values)
