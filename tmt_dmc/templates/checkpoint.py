"""Template checkpoints: one self-describing `.pt` file per motion.

A checkpoint holds the networks' weights (the observation normalizer included), the
configuration that rebuilds them, the motion's content hash, and metadata: samples
used, wall-clock hours, samples per hour, code version. Training checkpoints add the
optimizer and counters so that `--resume` continues where a killed run stopped; the
shipped ones in `checkpoints/` drop them to stay small. Writes are atomic.

Each file written by `save` also stores `content_hash`, the hash of its weights; `load`
recomputes it and refuses a file whose weights no longer match (flipped bytes), or whose
weights are not all finite. Checkpoints written before the hash was stored load on the
finiteness check alone.
"""

import hashlib
import os

import numpy as np
import torch

from tmt_dmc import utils

FORMAT = "tmt_dmc.template/1"
SHIPPED_DIR = os.path.join(os.path.dirname(__file__), "checkpoints")


def check_same_reference(saved, expected_hash, path):
  """Refuses to resume `saved` (a checkpoint payload read from `path`) on a motion whose
  reference has changed since: its weights would go on learning another cycle under the
  old run's counters, and the template would carry the new hash for both."""
  found = saved.get("metadata", {}).get("motion_hash")
  if found is not None and found != expected_hash:
    raise ValueError(
      f"--resume: {path} was trained on another reference of its motion (motion hash "
      f"{found}; the installed one hashes to {expected_hash}); to train on from its "
      f"weights, start a new run: --init_from={path} and another --run_dir"
    )


def motion_hash(motion):
  """A content hash of a motion's reference (its densely sampled joint angles and root).

  A stride-scaled motion's hash covers every tabulated stride (and their footfalls, where
  they differ), so a template trained on one cycle does not pass for one trained on
  strides that scale with speed.
  """
  phases = np.linspace(0.0, 1.0, 97, endpoint=False)
  digest = hashlib.sha256()
  arrays = [
    motion.joint_angles(phases),
    motion.root_height(phases),
    motion.root_velocity(phases),
    np.asarray([motion.period]),
  ]
  for speed in getattr(motion, "speeds", ()):
    arrays += [np.asarray([speed]), motion.joint_angles(phases, speed)]
    if not motion.shared_footfalls:  # (families that share theirs keep their hashes)
      arrays.append(motion.foot_contacts(phases, speed).astype(np.float64))
  for array in arrays:
    # + 0.0 turns -0.0 into 0.0: an angle that is zero up to rounding noise (the last
    # bits of sin and cos differ between CPUs) must not change the hash by its sign.
    rounded = np.ascontiguousarray(np.round(array, 6), dtype=np.float64) + 0.0
    digest.update(rounded.tobytes())
  return digest.hexdigest()[:16]


def content_hash(payload):
  """A hash of a checkpoint's weights (actor and critic, normalizer included)."""
  digest = hashlib.sha256()
  for part in ("actor", "critic"):
    for key, tensor in sorted(payload[part].items()):
      digest.update(key.encode())
      digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
  return digest.hexdigest()[:16]


def save(path, payload):
  """Writes `payload` to `path` atomically (a temporary file, then a rename), with the
  content hash of its weights (checked by `load`)."""
  check_weights(payload, where=path)
  stored = {"format": FORMAT, **payload, "content_hash": content_hash(payload)}
  with utils.atomic_write(path) as file:
    torch.save(stored, file)


def check_weights(payload, where="checkpoint"):
  """Raises ValueError naming `where` unless `payload` holds the parts of a checkpoint
  (`config` and `metadata` dicts, `actor` and `critic` weights), its weights are all
  finite, and they match the stored `content_hash` (where the file has one)."""
  if not isinstance(payload, dict):
    raise ValueError(f"{where}: expected a checkpoint dict, found {type(payload).__name__}")
  missing = [key for key in ("config", "metadata", "actor", "critic") if key not in payload]
  if missing:
    raise ValueError(
      f"{where}: not a complete checkpoint, it lacks {missing} (a checkpoint holds config, "
      "metadata, actor and critic)"
    )
  for key in ("config", "metadata", "actor", "critic"):
    if not isinstance(payload[key], dict):
      raise ValueError(f"{where}: {key!r} must be a dict, found {type(payload[key]).__name__}")
  broken = [
    f"{part}.{key}"
    for part in ("actor", "critic")
    for key, tensor in payload[part].items()
    if not isinstance(tensor, torch.Tensor)
    or (tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()))
  ]
  if broken:
    raise ValueError(
      f"{where}: weights that are not finite tensors (NaN or infinite): {broken[:6]}"
      f"{' ...' if len(broken) > 6 else ''}; the checkpoint cannot act, retrain or restore it"
    )
  stored = payload.get("content_hash")
  if stored is not None and content_hash(payload) != stored:
    raise ValueError(
      f"{where}: its weights hash to {content_hash(payload)}, not to the {stored} stored when it "
      "was written: the file is corrupt; restore it or retrain"
    )


def load(path):
  """Reads a checkpoint, checking that it is one and that its weights are intact
  (`check_weights`)."""
  path = os.fspath(path)
  if not os.path.exists(path):
    raise FileNotFoundError(f"no template checkpoint at {path}")
  try:
    payload = torch.load(path, map_location="cpu", weights_only=False)
  except Exception as error:  # noqa: BLE001 - any unreadable file is the same problem
    raise ValueError(f"{path} is not a readable template checkpoint: {error}") from error
  if not isinstance(payload, dict) or payload.get("format") != FORMAT:
    found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
    raise ValueError(f"{path}: expected a checkpoint of format {FORMAT!r}, found {found!r}")
  check_weights(payload, where=path)
  return payload


def shipped_path(motion_name):
  return os.path.join(SHIPPED_DIR, f"{motion_name}.pt")
