"""The `.npz` clip format: one motion cycle, tabulated over phase, for your own motions.

A clip is a NumPy `.npz` archive (`np.load(path)` reads it) holding one cycle of a motion
sampled at K phases. Bring your own cycles (retargeted motion capture, another
generator) by writing these arrays; `load_clip` turns the file into a `Motion`.

Arrays (K samples; float64 unless noted; lengths in metres, angles in radians):

  phase                  (K,)      strictly increasing, phase[0] == 0, phase[-1] < 1; the
                                   cycle closes from the last sample back to the first.
  joint_angles           (K, J)    in the character's `joint_names` order (J = 12 for the
                                   quadruped, `tmt_dmc.characters.get("quadruped")`).
  joint_velocities       (K, J)    rad/s, same order.
  root_height            (K,)      torso origin above the ground.
  root_orientation       (K, 4)    unit wxyz quaternion of the torso in the heading frame.
  root_velocity          (K, 3)    m/s, in the heading frame (x forward, z up).
  root_angular_velocity  (K, 3)    rad/s, in the heading frame.
  foot_positions         (K, F, 3) foot-sphere centres in the heading frame, feet in the
                                   character's `feet` order; z is the height above the ground.
  foot_contacts          (K, F)    bool (or 0/1): the foot is in stance.

Scalars (0-d arrays):

  name            str     the motion's name.
  period          float   seconds per cycle, positive.
  format_version  int     `FORMAT_VERSION` (2; version 1 files, which have no
                          character, load as the quadruped's).
  character       str     the registered character's name (`tmt_dmc.characters`).

Optional:

  speed_range     (2,)    the speed directive's (low, high), m/s, holding the mean speed
                          (default: 0.75 and 1.25 times the mean speed; `Motion.speed_range`).
  stride_speeds   (C,)    a stride family (format version 3): C >= 2 cycles of one gait at
                          these increasing mean speeds and one period, blended by the speed
                          directive (`StrideScaledMotion`). Every array above but `phase`
                          then has a leading axis of C; `foot_contacts` may instead be one
                          (K, F) schedule that every cycle shares. `nominal_speed` (scalar,
                          one of `stride_speeds`) names the cycle a query without a speed
                          gets.

The heading frame is the world translated with the root's ground point and turned with
its yaw. Every array must be finite. Other keys are ignored. The root's travel is not
stored: `Motion.root_position` integrates `root_velocity`.

`save_clip` writes atomically: it writes a temporary file in the target's directory and
renames it over the target, so a failed save leaves no half-written clip behind.
"""

import os

import numpy as np

from tmt_dmc import characters, utils
from tmt_dmc.motions.motion import FIELDS, Motion, StrideScaledMotion, check_speed_range

FORMAT_VERSION = 2
STRIDE_FAMILY_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
CLIPS_DIR = os.path.join(os.path.dirname(__file__), "clips")
ARRAY_KEYS = ("phase",) + tuple(FIELDS)
# What every cycle of a stride family shares (stored once); its footfalls too, if shared.
_SHARED_BY_STRIDES = ("phase",)
SCALAR_KEYS = ("name", "period", "format_version")


def clip_path(name, stride_speed=None):
  """Path of the shipped clip of the named motion: its nominal cycle's, or with
  `stride_speed` (m/s) the stride tabulated at that speed (`<name>@<speed>.npz`)."""
  if stride_speed is None:
    return os.path.join(CLIPS_DIR, f"{name}.npz")
  return os.path.join(CLIPS_DIR, f"{name}@{stride_speed:.3f}.npz")


def clip_arrays(motion):
  """The clip format's arrays of `motion`, as a dict (what `save_clip` writes)."""
  if not isinstance(motion, Motion):
    raise TypeError(f"a clip needs a Motion; got {type(motion).__name__}")
  arrays = {key: np.asarray(motion.samples[key]) for key in ARRAY_KEYS}
  version = FORMAT_VERSION
  if isinstance(motion, StrideScaledMotion):
    version = STRIDE_FAMILY_VERSION
    for key in ARRAY_KEYS:
      shared = key == "foot_contacts" and motion.shared_footfalls
      if key not in _SHARED_BY_STRIDES and not shared:
        arrays[key] = np.stack([np.asarray(cycle.samples[key]) for cycle in motion.cycles])
    arrays["stride_speeds"] = np.array(motion.speeds, dtype=np.float64)
    arrays["nominal_speed"] = np.array(motion.speed, dtype=np.float64)
  arrays["name"] = np.array(motion.name)
  arrays["period"] = np.array(motion.period, dtype=np.float64)
  arrays["format_version"] = np.array(version, dtype=np.int64)
  arrays["character"] = np.array(motion.character)
  if not np.allclose(motion.speed_range, check_speed_range(None, motion.speed, motion.name)):
    arrays["speed_range"] = np.array(motion.speed_range)
  return arrays


def save_clip(motion, path):
  """Writes `motion` to `path` as an `.npz` clip, atomically.

  Args:
    motion: a `Motion`.
    path: the file to write (used as given: no ".npz" is appended).
  """
  arrays = clip_arrays(motion)
  with utils.atomic_write(os.fspath(path)) as file:
    np.savez_compressed(file, **arrays)


def _scalar(arrays, key, path):
  value = arrays[key]
  if value.shape != ():
    raise ValueError(f"{path}: {key!r} must be a scalar (a 0-d array); got shape {value.shape}")
  return value[()]


def load_clip(path):
  """The `Motion` stored in the `.npz` clip at `path`, validated.

  Raises:
    FileNotFoundError: if there is no such file.
    ValueError: naming the file and what was expected, if it is not a readable `.npz`
      archive (truncated, corrupt) or does not hold a valid clip (a missing key, a wrong
      shape, a non-increasing phase, non-finite values, another format version).
  """
  path = os.fspath(path)
  if not os.path.exists(path):
    raise FileNotFoundError(f"no clip at {path}")
  return motion_from_arrays(utils.read_npz(path, "an .npz clip archive"), path)


def motion_from_arrays(arrays, path):
  """The `Motion` of a dict in the clip format (a clip file's or a checkpoint's), validated;
  errors name `path`, where the arrays came from."""
  missing = [key for key in ARRAY_KEYS + SCALAR_KEYS if key not in arrays]
  if missing:
    raise ValueError(
      f"{path}: missing {missing}; a clip needs arrays {list(ARRAY_KEYS)} and scalars "
      f"{list(SCALAR_KEYS)} (see tmt_dmc.motions.clip)"
    )
  version = _scalar(arrays, "format_version", path)
  if not np.issubdtype(np.asarray(version).dtype, np.integer) or (
    int(version) not in READABLE_VERSIONS
  ):
    raise ValueError(f"{path}: format_version must be one of {READABLE_VERSIONS}; got {version!r}")
  character = characters.DEFAULT
  if int(version) >= 2:
    if "character" not in arrays:
      raise ValueError(f"{path}: a version-2 clip needs the scalar 'character'")
    character = _scalar(arrays, "character", path)
    if not isinstance(character, str) or character not in characters.names():
      raise ValueError(
        f"{path}: 'character' must name a registered character "
        f"({', '.join(characters.names())}); got {character!r}"
      )
  name = _scalar(arrays, "name", path)
  if not isinstance(name, str) or not name:
    raise ValueError(f"{path}: 'name' must be a non-empty string; got {name!r}")
  period = _scalar(arrays, "period", path)
  if not np.issubdtype(np.asarray(period).dtype, np.floating) and not np.issubdtype(
    np.asarray(period).dtype, np.integer
  ):
    raise ValueError(f"{path}: 'period' must be a number of seconds; got {period!r}")
  samples = {key: arrays[key] for key in ARRAY_KEYS}
  speed_range = arrays.get("speed_range")
  if speed_range is not None and not np.issubdtype(np.asarray(speed_range).dtype, np.number):
    raise ValueError(f"{path}: 'speed_range' must be two speeds in m/s; got {speed_range!r}")
  if int(version) == STRIDE_FAMILY_VERSION:
    return _stride_family(arrays, samples, (name, float(period), path, character, speed_range))
  return Motion(
    name, float(period), samples, where=path, character=character, speed_range=speed_range
  )


def _stride_family(arrays, samples, about):
  """The `StrideScaledMotion` of a version-3 clip's arrays (see the module docstring)."""
  name, period, path, character, speed_range = about
  for key in ("stride_speeds", "nominal_speed"):
    if key not in arrays:
      raise ValueError(f"{path}: a version-3 clip (a stride family) needs {key!r}")
  speeds = np.asarray(arrays["stride_speeds"], dtype=np.float64)
  if speeds.ndim != 1 or len(speeds) < 2:
    raise ValueError(f"{path}: 'stride_speeds' must be (C,) speeds, C >= 2; got {speeds.shape}")
  cycles = []
  for k in range(len(speeds)):
    cycle = {}
    for key in ARRAY_KEYS:
      value = np.asarray(samples[key])
      shared = key == "foot_contacts" and value.ndim == 2
      if key not in _SHARED_BY_STRIDES and not shared:
        if value.ndim < 1 or value.shape[0] != len(speeds):
          raise ValueError(
            f"{path}: {key!r} needs a leading axis of {len(speeds)} (one per stride speed); "
            f"got shape {value.shape}"
          )
        value = value[k]
      cycle[key] = value
    where = f"{path} (stride {k}, {speeds[k]:.3f} m/s)"
    cycles.append(Motion(name, period, cycle, where=where, character=character))
  for cycle, speed in zip(cycles, speeds, strict=True):
    if abs(cycle.speed - speed) > 1e-6:
      raise ValueError(
        f"{path}: stride {speed:.6f} m/s in 'stride_speeds', but its cycle's mean speed "
        f"is {cycle.speed:.6f} m/s"
      )
  nominal = float(_scalar(arrays, "nominal_speed", path))
  return StrideScaledMotion(cycles, nominal, speed_range=speed_range)
