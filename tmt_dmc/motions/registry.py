"""The open motion registry: built-in motions and users' own, by name or clip path.

The built-in motions (`library.MOTIONS`) register themselves (`tmt_dmc.motions` imports them). A user
registers theirs in one call:

    motions.register("bound", "my_clips/bound.npz")   # a clip file (`tmt_dmc.motions.clip`)
    motions.register("hop", make_hop)                  # a function returning a `Motion`
    motions.register(my_motion)                        # a `Motion` itself, under its name

`get(name_or_path)` returns the `Motion` (built once, then cached: a `Motion` is
read-only); a path to a `.npz` clip registers that clip under its stored name first, so
every command that takes `--motion` or `--vocab` takes a name or a clip path.
"""

import functools
import os

from tmt_dmc import characters
from tmt_dmc.motions.clip import load_clip
from tmt_dmc.motions.motion import Motion

_SOURCES = {}  # name -> callable returning the Motion
_CACHE = {}
_CHARACTERS = {}  # name -> character name, when told at registration (no need to build)


def is_clip_path(value):
  """True for a string that names a clip file (ends in .npz) rather than a motion name."""
  return isinstance(value, str | os.PathLike) and os.fspath(value).endswith(".npz")


def _checked(name, motion, where):
  if not isinstance(motion, Motion):
    raise TypeError(f"{where} must give a Motion; got {type(motion).__name__}")
  if motion.name != name:
    raise ValueError(f"{where} gives a motion named {motion.name!r}, registered as {name!r}")
  return motion


def register(name_or_motion, source=None, overwrite=False, character=None):
  """Registers a motion; returns its name.

  Args:
    name_or_motion: the name to register under, or a `Motion` (registered under its name).
    source: a clip path (`.npz`), or a function of no arguments returning the `Motion`.
    overwrite: replace a motion registered under the same name. Without it a taken name
      is an error, unless the source is the same clip file again.
    character: the motion's character, if known: `names(character)` then need not build
      it (checked when it is built).

  Raises:
    ValueError: for a taken name, or a source that is neither a clip path nor callable.
  """
  if isinstance(name_or_motion, Motion):
    motion, name = name_or_motion, name_or_motion.name

    def factory():
      return motion

  else:
    name = str(name_or_motion)
    if not name or is_clip_path(name):
      raise ValueError(f"a motion's name must be a non-empty word, not a path; got {name!r}")
    if is_clip_path(source):
      path = os.path.abspath(os.fspath(source))
      factory = functools.partial(load_clip, path)
      factory.clip_path = path
    elif callable(source):
      factory = source
    else:
      raise ValueError(
        f"register({name!r}, source): source must be a .npz clip path or a function "
        f"returning a Motion; got {source!r}"
      )
  if name in _SOURCES and not overwrite:
    same_clip = getattr(_SOURCES[name], "clip_path", None) == getattr(factory, "clip_path", 0)
    if not same_clip:
      raise ValueError(
        f"a motion named {name!r} is registered already; pass overwrite=True to replace it"
      )
    return name
  _SOURCES[name] = factory
  _CACHE.pop(name, None)
  _CHARACTERS.pop(name, None)
  if isinstance(name_or_motion, Motion):
    _CHARACTERS[name] = name_or_motion.character
  elif character is not None:
    _CHARACTERS[name] = characters.get(character).name
  return name


def unregister(name):
  """Removes a registered motion (a user's; built-ins can be re-registered with overwrite)."""
  if name not in _SOURCES:
    raise ValueError(f"no motion named {name!r} is registered")
  del _SOURCES[name]
  _CACHE.pop(name, None)
  _CHARACTERS.pop(name, None)


def resolve(name_or_path):
  """The registered name for a motion name or a clip path (registering the clip)."""
  if is_clip_path(name_or_path):
    path = os.fspath(name_or_path)
    motion = load_clip(path)
    register(motion.name, path)
    _CACHE.setdefault(motion.name, motion)
    return motion.name
  name = str(name_or_path)
  if name not in _SOURCES:
    raise ValueError(
      f"unknown motion {name!r}; registered motions: {', '.join(_SOURCES)} "
      "(or give a .npz clip path)"
    )
  return name


def get(name_or_path):
  """The `Motion` of a registered name or of a `.npz` clip path (registered on first use).

  Raises:
    ValueError: for a name that is not registered, listing the registered names.
  """
  name = resolve(name_or_path)
  if name not in _CACHE:
    motion = _checked(name, _SOURCES[name](), f"motion {name!r}'s source")
    told = _CHARACTERS.get(name, motion.character)
    if motion.character != told:
      raise ValueError(
        f"motion {name!r} was registered for {told!r}, built for {motion.character!r}"
      )
    _CACHE[name] = motion
  return _CACHE[name]


def names(character=None):
  """Registered motion names in registration order (those of `character`, if given).

  Filtering by character builds the motions registered without one (once: they are cached).
  """
  if character is None:
    return tuple(_SOURCES)
  wanted = characters.get(character).name

  def of(name):
    return _CHARACTERS[name] if name in _CHARACTERS else get(name).character

  return tuple(name for name in _SOURCES if of(name) == wanted)


def check_names(values, what="motion"):
  """Resolves each of `values` (names or clip paths) to a registered name, in order.

  Raises:
    ValueError: naming every unknown entry and the registered names.
  """
  resolved, unknown = [], []
  for value in values:
    try:
      resolved.append(resolve(value))
    except (ValueError, FileNotFoundError):
      unknown.append(value)
  if unknown:
    raise ValueError(
      f"unknown {what}s {unknown}; registered: {', '.join(_SOURCES)} (or .npz clip paths)"
    )
  return resolved


def names_from_flag(values, flag):
  """`check_names` for a command-line flag: an `absl.app.UsageError` naming the flag."""
  from absl import app

  if not values:
    raise app.UsageError(f"{flag} needs at least one motion (a registered name or a .npz clip)")
  try:
    return check_names(values)
  except ValueError as error:
    raise app.UsageError(f"{flag}: {error}") from error
