"""Small shared helpers: atomic file writes, safe .npz reads, JSON output, the code version, bins."""

import contextlib
import datetime
import json
import os
import platform
import subprocess
import tempfile
import zipfile
import zlib

import numpy as np


@contextlib.contextmanager
def atomic_write(path, mode="wb"):
  """Yields a file object; on success it replaces `path` at once, on failure nothing.

  The data goes to a temporary file in the same folder, is flushed and fsynced, and is
  renamed over `path`; whatever goes wrong (an interrupt included), the partial file is
  removed and `path` keeps its previous content.
  """
  path = os.fspath(path)
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  handle, temporary = tempfile.mkstemp(
    dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".tmp"
  )
  try:
    with os.fdopen(handle, mode) as file:
      yield file
      file.flush()
      os.fsync(file.fileno())
    os.replace(temporary, path)
  except BaseException:
    if os.path.exists(temporary):
      os.remove(temporary)
    raise


@contextlib.contextmanager
def atomic_path(path):
  """Yields a temporary path (same folder and suffix) that replaces `path` on success."""
  path = os.fspath(path)
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  handle, temporary = tempfile.mkstemp(
    dir=directory, prefix=f".{os.path.basename(path)}.", suffix=os.path.splitext(path)[1]
  )
  os.close(handle)
  try:
    yield temporary
    os.replace(temporary, path)
  finally:
    if os.path.exists(temporary):
      os.remove(temporary)


def write_json(path, value):
  """Writes `value` as indented JSON to `path`, atomically."""
  with atomic_write(path, "w") as file:
    json.dump(value, file, indent=2)


def code_version():
  """The short git commit of this checkout, or "unknown"."""
  try:
    return subprocess.run(
      ["git", "rev-parse", "--short", "HEAD"],
      capture_output=True,
      text=True,
      check=True,
      cwd=os.path.dirname(os.path.abspath(__file__)),
    ).stdout.strip()
  except (OSError, subprocess.CalledProcessError):
    return "unknown"


def _cpu_model():
  try:
    with open("/proc/cpuinfo") as cpuinfo:
      for line in cpuinfo:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or platform.machine()


def machine_info():
  """The machine and library versions a benchmark figure was measured with."""
  import mujoco
  import torch
  import torchrl

  return {
    "cpu_count": os.cpu_count(),
    "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
    "cpu_model": _cpu_model(),
    "platform": platform.platform(),
    "python": platform.python_version(),
    "torch": torch.__version__,
    "torchrl": torchrl.__version__,
    "mujoco": mujoco.__version__,
    "torch_num_threads": torch.get_num_threads(),
    "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    "code_version": code_version(),
  }


def bins_of(values, edges):
  """(edge pair, mask) for each bin of `edges` over `values`: [e_k, e_k+1), the last
  bin closed, so that every value in [edges[0], edges[-1]] falls in exactly one."""
  last = len(edges) - 2
  for k in range(last + 1):
    upper = values <= edges[k + 1] if k == last else values < edges[k + 1]
    yield (round(float(edges[k]), 3), round(float(edges[k + 1]), 3)), (values >= edges[k]) & upper


def read_npz(path, expected):
  """Every array of the `.npz` archive at `path`, read now; ValueError naming `expected`.

  A truncated or corrupt member fails only when read, so all are read here, and any
  unreadable file (not a zip, a lone `.npy`, a broken member) is the same clear error.
  """
  unreadable = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, KeyError)
  try:
    archive = np.load(path, allow_pickle=False)
  except unreadable as error:
    raise ValueError(f"{path}: not readable as {expected} ({error})") from error
  if not isinstance(archive, np.lib.npyio.NpzFile):
    raise ValueError(f"{path}: a single .npy array, not {expected}")
  try:
    with archive:
      return {key: archive[key] for key in archive.files}
  except unreadable as error:
    raise ValueError(
      f"{path}: not readable as {expected}; truncated or corrupt? ({error})"
    ) from error
