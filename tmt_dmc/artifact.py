"""One saved `UnifiedController`: its templates, its tensor and its options in one file.

The file is a zip archive (no pickle anywhere) of:

  header.json               {"format": "tmt_dmc.unified_controller", "format_version": 1,
                             "options": {UnifiedOptions fields}, "vocabulary": [...],
                             "templates": {motion: {"config", "metadata", "extra",
                                           "content_hash", "sha256"}},
                             "tensor": {"sha256"} or null}
  templates/<motion>.npz    the template's weights as numpy arrays (`actor:<key>`,
                             `critic:<key>`; a user's clip as `motion_clip:<key>`)
  tensor.npz                the transition tensor, as `tensor.storage` writes it

`load` checks every member against the header's sha256, every template's weights against
its `content_hash`, and the tensor against the templates' hashes (`storage.load`): a file
whose template was changed is refused with an error naming that template. A loaded
controller acts bit for bit as the saved one.
"""

import dataclasses
import hashlib
import io
import json
import os
import tempfile
import zipfile

import numpy as np
import torch

from tmt_dmc import utils
from tmt_dmc.templates.controller import TemplateController
from tmt_dmc.tensor import storage
from tmt_dmc.tensor.quality import Preferences

FORMAT = "tmt_dmc.unified_controller"
FORMAT_VERSION = 1
PARTS = ("actor", "critic", "motion_clip")


def _sha256(data):
  return hashlib.sha256(data).hexdigest()


def _options_json(options):
  fields = dataclasses.asdict(options)
  if options.preferences is not None:
    fields["preferences"] = dataclasses.asdict(options.preferences)
  if options.route_reliability is not None:
    fields["route_reliability"] = [
      [source, destination, float(rate)]
      for (source, destination), rate in options.route_reliability.items()
    ]
  return fields


def _options_from_json(fields, where):
  from tmt_dmc.unified import UnifiedOptions

  fields = dict(fields)
  if fields.get("preferences") is not None:
    fields["preferences"] = Preferences(**fields["preferences"])
  if fields.get("route_reliability") is not None:
    fields["route_reliability"] = {(s, d): rate for s, d, rate in fields["route_reliability"]}
  # Saved before the Value Function had a timing of its own: it switched at once.
  fields.setdefault("value_ratio", 0.0)
  known = {field.name for field in dataclasses.fields(UnifiedOptions)}
  unknown = sorted(set(fields) - known)
  if unknown:
    raise ValueError(f"{where}: options {unknown} are not UnifiedOptions fields ({sorted(known)})")
  return UnifiedOptions(**fields)


RESUME_STATE = ("optimizer", "torch_rng", "iteration")


def _template_member(template):
  """(npz bytes of the weights and clip, the header record) of a template."""
  payload = template.payload
  arrays = {}
  for part in PARTS:
    for key, value in (payload.get(part) or {}).items():
      value = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
      arrays[f"{part}:{key}"] = value
  buffer = io.BytesIO()
  np.savez_compressed(buffer, **arrays)
  data = buffer.getvalue()
  # A run's checkpoint used as a template also holds its resume state, which does not act.
  skipped = (*PARTS, "config", "metadata", "content_hash", *RESUME_STATE)
  extra = {k: v for k, v in payload.items() if k not in skipped}
  record = {
    "config": payload["config"],
    "metadata": payload["metadata"],
    "extra": extra,
    "content_hash": template.content_hash,
    "sha256": _sha256(data),
  }
  return data, record


def save(controller, path):
  """Writes `controller` (templates, tensor, options) to `path` as one zip, atomically."""
  if controller.selection == "verified":
    raise ValueError(
      "a controller with selection='verified' holds fresh samples (`verification`) that "
      "save does not store; save one of another selection"
    )
  if controller.tensor is None and controller.selection not in ("random", "value"):
    raise ValueError(
      "this controller was given quality tables, not a tensor: save needs the tensor"
    )
  header = {
    "format": FORMAT,
    "format_version": FORMAT_VERSION,
    "options": _options_json(controller.options),
    "vocabulary": list(controller.templates),
    "templates": {},
    "tensor": None,
  }
  members = {}
  for name, template in controller.templates.items():
    members[f"templates/{name}.npz"], header["templates"][name] = _template_member(template)
  if controller.tensor is not None:
    with tempfile.TemporaryDirectory() as folder:
      written = os.path.join(folder, "tensor.npz")
      storage.save(controller.tensor, written)
      with open(written, "rb") as handle:
        members["tensor.npz"] = handle.read()
    header["tensor"] = {"sha256": _sha256(members["tensor.npz"])}
  text = json.dumps(header, indent=1, sort_keys=True, default=storage._plain)
  with utils.atomic_write(os.fspath(path)) as file:
    with zipfile.ZipFile(file, "w", zipfile.ZIP_STORED) as archive:
      archive.writestr("header.json", text)
      for member, data in members.items():
        archive.writestr(member, data)


def _read(path):
  """(header, {member: bytes}) of an archive written by `save`."""
  path = os.fspath(path)
  if not os.path.exists(path):
    raise FileNotFoundError(f"no saved controller at {path}")
  try:
    with zipfile.ZipFile(path) as archive:
      members = {name: archive.read(name) for name in archive.namelist()}
  except (OSError, zipfile.BadZipFile, ValueError) as error:
    raise ValueError(f"{path}: not a saved controller (a zip written by save): {error}") from error
  if "header.json" not in members:
    raise ValueError(f"{path}: no header.json; not a saved controller")
  header = json.loads(members["header.json"])
  if header.get("format") != FORMAT or header.get("format_version") != FORMAT_VERSION:
    raise ValueError(
      f"{path}: format {header.get('format')!r} version {header.get('format_version')!r}; "
      f"this code reads {FORMAT!r} version {FORMAT_VERSION}"
    )
  return header, members


def _template(path, name, record, members):
  member = f"templates/{name}.npz"
  data = members.get(member)
  changed = f"{path}: the template {name!r} was changed after saving"
  if data is None:
    raise ValueError(f"{path}: the header names the template {name!r} but {member} is missing")
  if _sha256(data) != record["sha256"]:
    raise ValueError(
      f"{changed} ({member} hashes to {_sha256(data)[:16]}, not {record['sha256'][:16]})"
    )
  with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
    payload = {"config": record["config"], "metadata": record["metadata"], **record["extra"]}
    for key in arrays.files:
      part, name_in_part = key.split(":", 1)
      value = arrays[key]
      if part != "motion_clip":
        value = torch.from_numpy(np.array(value))
      payload.setdefault(part, {})[name_in_part] = value
  payload["content_hash"] = record["content_hash"]
  try:
    return TemplateController(payload, where=f"{path} (template {name!r})")
  except ValueError as error:
    raise ValueError(f"{changed}: {error}") from error


def load(path):
  """The `UnifiedController` saved at `path`, checked (see the module's docstring)."""
  from tmt_dmc.unified import UnifiedController

  header, members = _read(path)
  options = _options_from_json(header["options"], path)
  templates = {
    name: _template(path, name, header["templates"][name], members) for name in header["vocabulary"]
  }
  tensor = None
  if header["tensor"] is not None:
    data = members.get("tensor.npz", b"")
    if _sha256(data) != header["tensor"]["sha256"]:
      raise ValueError(f"{path}: its tensor.npz was changed after saving (its hash differs)")
    with tempfile.TemporaryDirectory() as folder:
      written = os.path.join(folder, "tensor.npz")
      with open(written, "wb") as handle:
        handle.write(data)
      try:
        tensor = storage.load(written, expected_templates=storage.template_hashes(templates))
      except ValueError as error:
        raise ValueError(f"{path} (its tensor): {error}") from error
  return UnifiedController(templates, tensor, options)


def load_from_flag(path, vocabulary=None, flag="--controller"):
  """The controller saved at `path` for a command's `flag`; with `vocabulary`, one whose
  templates cover it.

  Raises:
    absl.app.UsageError: naming the flag, for a missing or refused file, or templates
      that do not cover `vocabulary`.
  """
  from absl import app

  try:
    controller = load(path)
  except (FileNotFoundError, ValueError) as error:
    raise app.UsageError(f"{flag}: {error}") from error
  missing = [name for name in vocabulary or () if name not in controller.templates]
  if missing:
    raise app.UsageError(
      f"{flag}={path}: its templates ({', '.join(controller.templates)}) lack {missing}, which "
      "the task needs"
    )
  return controller
