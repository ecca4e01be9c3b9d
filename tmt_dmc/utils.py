"""Small shared helpers: atomic file writes, safe .npz reads, JSON output, argument checks,
the code version, bins."""

import contextlib
import datetime
import json
import math
import numbers
import os
import platform
import subprocess
import tempfile
import zipfile
import zlib

import numpy as np


def _umask():
  """The process's umask: from /proc where Linux shows it, else by setting and restoring
  it (which another thread creating a file at that instant could see)."""
  try:
    with open("/proc/self/status") as status:
      for line in status:
        if line.startswith("Umask:"):
          return int(line.split()[1], 8)
  except (OSError, ValueError, IndexError):
    pass
  mask = os.umask(0o022)
  os.umask(mask)
  return mask


def _temporary_in(path, suffix):
  """(handle, name) of a new temporary file beside `path`, with the mode a plain `open`
  would give a new file (0666 less the umask): `mkstemp` alone makes it 0600, and the
  rename would hand that mode to `path`."""
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  handle, temporary = tempfile.mkstemp(
    dir=directory, prefix=f".{os.path.basename(path)}.", suffix=suffix
  )
  try:
    os.fchmod(handle, 0o666 & ~_umask())
  except BaseException:
    os.close(handle)
    os.remove(temporary)
    raise
  return handle, temporary


@contextlib.contextmanager
def atomic_write(path, mode="wb"):
  """Yields a file object; on success it replaces `path` at once, on failure nothing.

  The data goes to a temporary file in the same folder, is flushed and fsynced, and is
  renamed over `path`; whatever goes wrong (an interrupt included), the partial file is
  removed and `path` keeps its previous content.
  """
  path = os.fspath(path)
  handle, temporary = _temporary_in(path, ".tmp")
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
  handle, temporary = _temporary_in(path, os.path.splitext(path)[1])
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


def _range_text(low, high, low_open, high_open):
  if low is not None and high is not None:
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
  if low is not None:
    return f"{'>' if low_open else '>='} {low:g}"
  if high is not None:
    return f"{'<' if high_open else '<='} {high:g}"
  return "any finite number"


def check_finite(
  name, value, low=None, high=None, low_open=False, high_open=False, none=False, error=ValueError
):
  """`value` as a float, or `error` (ValueError; `absl.app.UsageError` for a command line)
  naming `name` (a flag, e.g. "--push_dv", or an argument) and the valid range, unless
  it is a finite number within [low, high] (`low_open`/`high_open`: that end excluded).
  `none`: None is accepted (and returned) as "not set".

  One check for every float a command line or an API takes: a NaN compares false with
  every bound, so it would pass `value < low` tests and poison a run.
  """
  if value is None and none:
    return None
  valid = _range_text(low, high, low_open, high_open)
  if isinstance(value, bool) or not isinstance(value, numbers.Real):
    raise error(f"{name} must be a finite number ({valid}); got {value!r}")
  number = float(value)
  if not math.isfinite(number):
    raise error(f"{name} must be a finite number ({valid}); got {value!r}")
  below = low is not None and (number <= low if low_open else number < low)
  above = high is not None and (number >= high if high_open else number > high)
  if below or above:
    raise error(f"{name} must be {valid}; got {value!r}")
  return number


def check_count(name, value, minimum=1, error=ValueError):
  """`value` as an int, or `error` naming `name` unless it is an integer >= `minimum`
  (counts: episodes, trials, worlds, epochs; 0 for seeds and other indices)."""
  if isinstance(value, bool) or not isinstance(value, numbers.Integral):
    raise error(f"{name} must be an integer >= {minimum}; got {value!r}")
  if value < minimum:
    raise error(f"{name} must be an integer >= {minimum}; got {value!r}")
  return int(value)


def check_writable(path, name, folder=False, error=ValueError):
  """Fails now, naming `name` and `path`, if an output cannot be written there: before the
  work whose results it would hold, not after. `folder`: `path` is an output folder
  (created if absent); else a file, whose folder is created if absent.

  Writes and removes a probe file: permission bits alone do not say (root ignores them,
  read-only mounts do not show in them).
  """
  path = os.fspath(path)
  if not folder and os.path.isdir(path):
    raise error(f"{name}={path} is a folder; expected a file path to write")
  directory = path if folder else os.path.dirname(os.path.abspath(path))
  try:
    os.makedirs(directory, exist_ok=True)
    with tempfile.TemporaryFile(dir=directory):
      pass
  except OSError as failure:
    reason = failure.strerror or type(failure).__name__
    raise error(f"{name}={path}: cannot write there ({reason}: {directory})") from failure
  return path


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


def available_cores():
  """The cores this process may run on: its CPU affinity (`taskset`, a pinned pytest-xdist
  worker), or every core where the platform has none. The default thread count of the
  physics, the PPO update and the population: threads beyond these only wait on each other
  (torch's OpenMP threads spin while they wait: over-subscribed, two learning tests side
  by side on two cores took 197 s, against 130 s pinned to one core each)."""
  if hasattr(os, "sched_getaffinity"):
    return max(1, len(os.sched_getaffinity(0)))
  return os.cpu_count() or 1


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
