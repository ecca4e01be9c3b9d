"""One self-describing `.npz` file per transition tensor, written atomically.

The archive holds the (M, P, M, Q, R) arrays `alive`, `diverged`, `duration`, `effort`,
`accuracy` and `filled`, optionally `speed` (each sample's destination speed directive; a
tensor built before it was recorded has none), and `header`, a 0-d string array of JSON:

  {"format": "tmt_dmc.transition_tensor", "format_version": 1,
   "vocabulary": [...], "source_cells": P, "destination_cells": Q, "repetitions": R,
   "metadata": {...},                          (the tensor's metadata, e.g. template hashes)
   "vocabulary_templates": [...]}              (the template hash of each vocabulary position)

`vocabulary_templates` ties each position of the arrays to its template: a header whose
vocabulary was reordered, or that names another motion than the one whose template filled
that position, fails to load (files written before it was recorded are checked by name
only). Every vocabulary motion must be a motion of this installation.

`np.load(path)` reads it. A partially filled tensor round-trips with its `filled` mask,
so population can be resumed chunk by chunk: `resume` opens (or starts) the file,
`update` merges a chunk's samples into it. Files are written to a temporary file in the
target's folder and renamed over it: a failed save leaves nothing half-written.
"""

import json
import os

import numpy as np

from tmt_dmc import characters, motions, utils
from tmt_dmc.tensor.transition_tensor import FIELDS, TEMPLATE_HASHES, TransitionTensor

FORMAT = "tmt_dmc.transition_tensor"
FORMAT_VERSION = 1
HEADER_KEYS = ("format", "format_version", "vocabulary", "source_cells", "destination_cells")
HEADER_KEYS += ("repetitions", "metadata")


DATA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")


def default_path(vocabulary):
  """Where the shipped tensor of `vocabulary` lives: data/<m1>_<m2>_....npz."""
  return os.path.join(DATA_DIR, "_".join(vocabulary) + ".npz")


def check_vocabulary(names, name="vocabulary", error=ValueError):
  """`names` as a tuple, or `error` naming `name` (e.g. "--vocab") unless they are two or
  more distinct motions of this installation: what a tensor is built over."""
  names = tuple(names)
  unknown = []
  for motion in names:
    try:
      motions.get(motion)
    except ValueError:
      unknown.append(motion)
  if unknown:
    raise error(f"{name}: unknown motions {unknown}; registered: {', '.join(motions.names())}")
  if len(names) < 2 or len(set(names)) != len(names):
    raise error(f"{name} takes two or more distinct motions to transition between; got {names}")
  return names


def rebuild_command(vocabulary, path=None, fresh=False):
  """The command that (re)builds the tensor of `vocabulary` at `path` (default: the shipped
  one, which needs --ship); `fresh`: over an existing file that cannot be resumed."""
  command = f"python -m tmt_dmc.tensor.build --vocab={','.join(vocabulary)}"
  if path is None or os.path.abspath(path) == os.path.abspath(default_path(vocabulary)):
    command += " --ship"
  else:
    command += f" --out={path}"
  return command + (" --noresume" if fresh else "")


def _plain(value):
  """NumPy scalars and arrays in metadata as JSON numbers and lists (they load as such)."""
  if isinstance(value, np.generic):
    return value.item()
  if isinstance(value, np.ndarray):
    return value.tolist()
  raise TypeError(f"{type(value).__name__} is not JSON-serializable")


def save(tensor, path):
  """Writes `tensor` to `path` (used as given) as a self-describing `.npz`, atomically.

  Metadata must be JSON-serializable; NumPy scalars and arrays are written as numbers
  and lists (and load as such).

  Raises:
    ValueError: if the metadata is not JSON-serializable.
  """
  if not isinstance(tensor, TransitionTensor):
    raise ValueError(f"save needs a TransitionTensor; got {type(tensor).__name__}")
  path = os.fspath(path)
  header = {
    "format": FORMAT,
    "format_version": FORMAT_VERSION,
    "vocabulary": list(tensor.vocabulary),
    "source_cells": tensor.source_cells,
    "destination_cells": tensor.destination_cells,
    "repetitions": tensor.repetitions,
    "metadata": tensor.metadata,
  }
  recorded = tensor.metadata.get(TEMPLATE_HASHES)
  if isinstance(recorded, dict) and all(m in recorded for m in tensor.vocabulary):
    header["vocabulary_templates"] = [recorded[m] for m in tensor.vocabulary]
  try:
    text = json.dumps(header, allow_nan=True, sort_keys=True, default=_plain)
  except (TypeError, ValueError) as error:
    raise ValueError(
      f"{path}: the tensor's metadata must be JSON-serializable ({error})"
    ) from error
  arrays = {name: getattr(tensor, name) for name in FIELDS}
  if tensor.speed is not None:
    arrays["speed"] = tensor.speed
  arrays["header"] = np.array(text)
  with utils.atomic_write(path) as file:
    np.savez_compressed(file, **arrays)


def _read(path):
  expected = f"a transition tensor .npz archive (arrays {list(FIELDS)} and a JSON header)"
  return utils.read_npz(path, expected)


def _header(arrays, path):
  if "header" not in arrays:
    raise ValueError(f"{path}: no 'header' entry; not a {FORMAT} file written by storage.save")
  raw = arrays["header"]
  if raw.shape != () or raw.dtype.kind != "U":
    raise ValueError(f"{path}: 'header' must be a 0-d string of JSON; got {raw.dtype} {raw.shape}")
  try:
    header = json.loads(str(raw[()]))
  except json.JSONDecodeError as error:
    raise ValueError(f"{path}: 'header' is not valid JSON ({error})") from error
  if not isinstance(header, dict):
    raise ValueError(f"{path}: 'header' must be a JSON object; got {type(header).__name__}")
  missing = [key for key in HEADER_KEYS if key not in header]
  if missing:
    raise ValueError(f"{path}: header lacks {missing}; expected keys {list(HEADER_KEYS)}")
  if header["format"] != FORMAT:
    raise ValueError(f"{path}: format {header['format']!r}, expected {FORMAT!r}")
  if header["format_version"] != FORMAT_VERSION:
    raise ValueError(
      f"{path}: format version {header['format_version']!r}; this code reads version "
      f"{FORMAT_VERSION}: rebuild with "
      f"{rebuild_command(header.get('vocabulary') or [], path, fresh=True)}"
    )
  return header


def _check_vocabulary(header, path):
  """Every vocabulary motion known here, and (where the file records it) each position's
  template hash that of the motion the header names there."""
  vocabulary = header["vocabulary"]
  if not isinstance(vocabulary, list) or not all(isinstance(m, str) for m in vocabulary):
    raise ValueError(f"{path}: header 'vocabulary' must be a list of motion names")
  unknown = []
  for name in vocabulary:
    try:
      motions.get(name)
    except ValueError:
      unknown.append(name)
  if unknown:
    raise ValueError(
      f"{path}: the header's vocabulary names {unknown}, which are not motions of this "
      f"installation ({', '.join(motions.MOTIONS)}); a tensor is of known motions"
    )
  positional = header.get("vocabulary_templates")
  recorded = header["metadata"].get(TEMPLATE_HASHES)
  if positional is None or not isinstance(recorded, dict):
    return
  owners = {value: name for name, value in recorded.items()}
  if not isinstance(positional, list) or len(positional) != len(vocabulary):
    raise ValueError(f"{path}: header 'vocabulary_templates' must list one hash per motion")
  wrong = [
    f"position {k} is {name!r} but holds the samples of {owners.get(value, value)!r}'s template"
    for k, (name, value) in enumerate(zip(vocabulary, positional, strict=True))
    if recorded.get(name) != value
  ]
  if wrong:
    raise ValueError(
      f"{path}: the header's vocabulary order {vocabulary} does not match its template hashes' "
      f"owners ({'; '.join(wrong)}): the header was edited or reordered; rebuild with "
      f"{rebuild_command(vocabulary, path, fresh=True)}"
    )


def load(path, expected_templates=None):
  """The `TransitionTensor` stored at `path`, validated.

  Args:
    path: a file written by `save`.
    expected_templates: optional dict motion -> template content hash (of the templates
      installed now); every vocabulary motion named in it must match the hash recorded
      in the tensor's `metadata["templates"]`. Motions outside the vocabulary are
      ignored (a tensor may cover part of the installed templates).

  Raises:
    FileNotFoundError: if there is no such file.
    ValueError: naming the file and what was expected: not a readable archive
      (truncated, corrupt), a missing array or header key, another format version, a
      wrong shape or dtype, out-of-range outcomes, or template hashes that differ (naming
      those motions and the command to rebuild).
  """
  path = os.fspath(path)
  if not os.path.exists(path):
    raise FileNotFoundError(f"no transition tensor at {path}")
  arrays = _read(path)
  header = _header(arrays, path)
  missing = [name for name in FIELDS if name not in arrays]
  if missing:
    raise ValueError(f"{path}: missing arrays {missing}; a tensor needs {list(FIELDS)}")
  if not isinstance(header["metadata"], dict):
    raise ValueError(f"{path}: header 'metadata' must be a JSON object")
  _check_vocabulary(header, path)
  vocabulary = header["vocabulary"]
  try:
    shape = (
      len(vocabulary),
      int(header["source_cells"]),
      len(vocabulary),
      int(header["destination_cells"]),
      int(header["repetitions"]),
    )
  except (TypeError, ValueError) as error:
    raise ValueError(f"{path}: bad grid sizes in the header ({error})") from error
  for name in FIELDS:
    if arrays[name].shape != shape:
      raise ValueError(
        f"{path}: {name!r} has shape {arrays[name].shape}; the header's vocabulary and grid "
        f"(M, P, M, Q, R) expect {shape}"
      )
  try:
    tensor = TransitionTensor(
      vocabulary,
      **{name: arrays[name] for name in FIELDS},
      metadata=header["metadata"],
      speed=arrays.get("speed"),
    )
  except ValueError as error:
    raise ValueError(f"{path}: {error}") from error
  if expected_templates is not None:
    check_templates(tensor, expected_templates, where=path, path=path)
  return tensor


def read_header(path):
  """The JSON header of the tensor file at `path` (its vocabulary, grid and metadata),
  read before its motions need be registered: which templates to load for it.

  Raises:
    FileNotFoundError: if there is no such file.
    ValueError: as `load`, for an unreadable file or header.
  """
  path = os.fspath(path)
  if not os.path.exists(path):
    raise FileNotFoundError(f"no transition tensor at {path}")
  return _header(_read(path), path)


def load_for(templates, path=None):
  """The tensor of `templates`' motions (a dict motion -> loaded template), from `path` or
  the shipped file of their vocabulary, checked against the templates' hashes.

  The file may hold its motions in another order, and more motions than the templates
  (an extended tensor, `tensor.growth`): the result is then the file's sub-tensor of the
  templates' motions (`select`), in the file's order, so that consumers look motions up
  by name (`tensor.index(name)`), never by the templates' positions.

  Raises:
    FileNotFoundError: naming the file and the command that builds it, if it is absent.
    ValueError: as `load`; or naming the templates' motions the file lacks and the
      command that adds them to it.
  """
  vocabulary = tuple(templates)
  path = os.fspath(path or default_path(vocabulary))
  if not os.path.exists(path):
    raise FileNotFoundError(
      f"no transition tensor at {path}; build it with {rebuild_command(vocabulary, path)}"
    )
  tensor = load(path, expected_templates=template_hashes(templates))
  character = next(iter(templates.values())).character.name
  characters.check_same(character, tensor.metadata.get("character"), f"the tensor {path}")
  lacking = [name for name in vocabulary if name not in tensor.vocabulary]
  if lacking:
    raise ValueError(
      f"{path} holds {list(tensor.vocabulary)}, not {lacking}: add them with "
      f"python -m tmt_dmc.tensor.build --extend={path} --add={','.join(lacking)}"
    )
  if len(tensor.vocabulary) != len(vocabulary):
    tensor = select(tensor, vocabulary)
  return tensor


def select(tensor, motions_kept):
  """The sub-tensor of `tensor` over `motions_kept` (names of its vocabulary, in any
  order), in the tensor's order: a pure slice of its arrays, every sample bit for bit,
  with the metadata's per-motion entries (template hashes, steady states) of those motions.
  A slice that keeps no recorded speed has none (`speed` None), as a tensor built before
  speeds were recorded.

  Raises:
    ValueError: for a motion outside the vocabulary, or fewer than two motions.
  """
  wanted = set(motions_kept)
  unknown = sorted(wanted - set(tensor.vocabulary))
  if unknown:
    raise ValueError(f"the tensor's vocabulary {list(tensor.vocabulary)} has no {unknown}")
  names = tuple(name for name in tensor.vocabulary if name in wanted)
  if len(names) < 2:
    raise ValueError(f"a tensor keeps two or more motions to transition between; got {names}")
  index = np.array([tensor.index(name) for name in names])
  grid = np.ix_(index, range(tensor.source_cells), index)

  def sliced(array):
    return np.ascontiguousarray(array[grid])

  speed = None if tensor.speed is None else sliced(tensor.speed)
  if speed is not None and np.all(np.isnan(speed)):
    speed = None
  metadata = dict(tensor.metadata)
  for key in (TEMPLATE_HASHES, "steady_state"):
    if isinstance(metadata.get(key), dict):
      metadata[key] = {name: value for name, value in metadata[key].items() if name in wanted}
  arrays = {name: sliced(getattr(tensor, name)) for name in FIELDS}
  return TransitionTensor(names, **arrays, metadata=metadata, speed=speed)


def template_hashes(templates, vocabulary=None):
  """{motion: content hash} of loaded templates (those of `vocabulary`; default all), for
  `load(expected_templates=...)` and a tensor's metadata."""
  names = templates if vocabulary is None else vocabulary
  return {name: templates[name].content_hash for name in names}


def check_templates(tensor, expected_templates, where="tensor", path=None):
  """Raises ValueError naming each vocabulary motion whose recorded template hash differs
  (motion by motion, by name), and the command that rebuilds the file at `path`."""
  if not isinstance(expected_templates, dict):
    raise ValueError(
      f"expected_templates must be a dict motion -> hash; got {expected_templates!r}"
    )
  recorded = tensor.metadata.get(TEMPLATE_HASHES) or {}
  stale = []
  for motion in tensor.vocabulary:
    if motion in expected_templates and recorded.get(motion) != expected_templates[motion]:
      stale.append(
        f"{motion} (tensor built with {recorded.get(motion)!r}, installed "
        f"{expected_templates[motion]!r})"
      )
  if stale:
    raise ValueError(
      f"{where}: built with other templates than those installed for: {', '.join(stale)}; "
      f"rebuild it with {rebuild_command(tensor.vocabulary, path, fresh=path is not None)}"
    )


def _same_layout(first, other, where):
  if first.vocabulary != other.vocabulary or first.shape != other.shape:
    raise ValueError(
      f"{where}: layouts differ: vocabulary {first.vocabulary}, (M, P, M, Q, R) {first.shape} "
      f"vs vocabulary {other.vocabulary}, {other.shape}"
    )


def _equal(first, second):
  """Elementwise equality, NaN equal to NaN."""
  if first.dtype.kind == "f":
    return (first == second) | (np.isnan(first) & np.isnan(second))
  return first == second


def merge(*tensors, overwrite=False):
  """One tensor holding every filled sample of `tensors` (same vocabulary and grid).

  The result's metadata is the first tensor's. Template hashes recorded by two tensors
  must agree. A sample filled in several must hold the same outcomes unless `overwrite`
  (then the last one wins).

  Raises:
    ValueError: for no tensors, different layouts or template hashes, or conflicting
      samples.
  """
  if not tensors:
    raise ValueError("merge needs at least one TransitionTensor")
  result = tensors[0].copy()
  for position, tensor in enumerate(tensors[1:], start=1):
    where = f"merge: tensor {position}"
    _same_layout(result, tensor, where)
    mine, theirs = result.metadata.get(TEMPLATE_HASHES), tensor.metadata.get(TEMPLATE_HASHES)
    if mine is not None and theirs is not None and mine != theirs:
      differ = sorted(key for key in set(mine) | set(theirs) if mine.get(key) != theirs.get(key))
      raise ValueError(f"{where}: template hashes differ for {differ}; cannot merge")
    if mine is None and theirs is not None:
      result.metadata[TEMPLATE_HASHES] = theirs
    both = result.filled & tensor.filled
    if not overwrite and np.any(both):
      same = np.ones(both.sum(), dtype=bool)
      for name in FIELDS:
        same &= _equal(getattr(result, name)[both], getattr(tensor, name)[both])
      if not np.all(same):
        raise ValueError(
          f"{where}: {int((~same).sum())} samples filled in both with different outcomes; "
          "pass overwrite=True to keep the later ones"
        )
    taken = tensor.filled
    for name in FIELDS:
      getattr(result, name)[taken] = getattr(tensor, name)[taken]
    if tensor.speed is not None:
      if result.speed is None:
        result.speed = np.full(result.shape, np.nan)
      result.speed[taken] = tensor.speed[taken]
  return result


def update(path, tensor, expected_templates=None, overwrite=False):
  """Merges `tensor`'s filled samples into the file at `path` (created if absent); returns it.

  For resuming population chunk by chunk (one writer at a time: there is no file lock).
  """
  path = os.fspath(path)
  if os.path.exists(path):
    tensor = merge(load(path, expected_templates), tensor, overwrite=overwrite)
  elif expected_templates is not None:
    check_templates(tensor, expected_templates, where=path, path=path)
  save(tensor, path)
  return tensor


def resume(
  path,
  vocabulary,
  source_cells,
  destination_cells,
  repetitions,
  metadata=None,
  expected_templates=None,
):
  """The tensor at `path` if there is one (of this layout), else a fresh empty one.

  Raises:
    ValueError: if the file holds another vocabulary or grid (naming both), or see `load`.
  """
  fresh = TransitionTensor.empty(vocabulary, source_cells, destination_cells, repetitions, metadata)
  path = os.fspath(path)
  if not os.path.exists(path):
    return fresh
  tensor = load(path, expected_templates)
  _same_layout(tensor, fresh, f"{path} (delete it to start over)")
  return tensor
