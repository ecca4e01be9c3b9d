"""Motions: the built-in gait cycles of the quadruped, and users' own, in one registry.

`get(name_or_clip_path)` returns a `Motion`: one cycle indexed by phase in [0, 1),
answering joint angles and velocities, the root's height, orientation, velocities and
travel, foot positions and foot contacts at any phases, vectorized. The built-ins
(`MOTIONS`: trot, canter, jump, pace, stand, sit, and walk and pronk for growing a
vocabulary) register themselves; `register(...)` adds a user's (a `.npz` clip or a
generator), `names()` lists what is registered.

- `registry`: `register`, `get`, `names`, `resolve` (names or clip paths).
- `kinematics`: leg forward and inverse kinematics of a character.
- `balance`: the root's corrections that keep a cycle's centre of mass on its planned path
  and its angular momentum constant in flight, for any generator's cycles.
- `gait`: the generator (`GaitParameters` -> `Gait` -> `Motion`).
- `library`: the built-ins' parameters.
- `clip`: the `.npz` clip format (`save_clip`, `load_clip`), for bringing your own cycles.
- `export`: `python -m tmt_dmc.motions.export --out_dir=DIR` regenerates `clips/`.
"""

import dataclasses
import functools
import os

from tmt_dmc import characters
from tmt_dmc.motions import balance, kinematics, registry
from tmt_dmc.motions.clip import (
  FORMAT_VERSION,
  clip_arrays,
  clip_path,
  load_clip,
  motion_from_arrays,
  save_clip,
)
from tmt_dmc.motions.gait import Gait, GaitParameters, ballistic_knots
from tmt_dmc.motions.library import (
  MOTIONS,
  RECORDED_MOTIONS,
  SPEED_RANGE_FACTORS,
  STRIDE_SPEED_FACTORS,
  num_samples,
  parameters,
  speed_range,
  stride_speeds,
)
from tmt_dmc.motions.motion import Motion, StrideScaledMotion, check_phase
from tmt_dmc.motions.registry import (
  check_names,
  get,
  is_clip_path,
  names,
  names_from_flag,
  register,
  resolve,
  unregister,
)


def builtin(name, generate=False):
  """The named built-in motion of `MOTIONS`: its shipped clips, or the generator's.

  A motion of `STRIDE_SPEED_FACTORS` is a `StrideScaledMotion`, its strides tabulated
  across its directive range; one of `SPEED_RANGE_FACTORS` has that speed range. The
  tables are read from the shipped `clips/` (`<name>.npz`, and `<name>@<speed>.npz` per
  other stride), which hold the generator's samples bit for bit (a test keeps them in
  step; `python -m tmt_dmc.motions.export` rewrites them): a balanced reference takes
  seconds to generate and milliseconds to read. With `generate`, or where a clip is
  missing, the generator builds them. A motion of `RECORDED_MOTIONS` reads its recorded
  stride family (`clips/<name>.npz`); with `generate`, the generator's cycles it was
  recorded from.

  Raises:
    ValueError: for a name not in `MOTIONS`, listing the built-ins; for a recorded clip
      that is not the motion's stride family.
    FileNotFoundError: for a recorded motion whose clip is missing.
  """
  params, own_range = parameters(name), speed_range(name)
  if name in RECORDED_MOTIONS and not generate:
    return _recorded(name)
  speeds = stride_speeds(name) or (params.speed,)
  cycles = [_builtin_cycle(params, speed, name, generate) for speed in speeds]
  if len(cycles) > 1:
    return StrideScaledMotion(cycles, params.speed, speed_range=own_range)
  (motion,) = cycles
  if own_range is None:
    return motion
  return Motion(
    name, motion.period, motion.samples, character=motion.character, speed_range=own_range
  )


def _recorded(name):
  """The recorded stride family of a built-in of `RECORDED_MOTIONS`, checked against the
  library's strides and range."""
  path = clip_path(name)
  if not os.path.exists(path):
    raise FileNotFoundError(
      f"no recorded reference of the built-in {name!r} at {path}; reinstall the package "
      f"(its generator's cycles are motions.builtin({name!r}, generate=True))"
    )
  motion = load_clip(path)
  expected = stride_speeds(name)
  speeds = tuple(getattr(motion, "speeds", ()))
  if (
    motion.name != name
    or len(speeds) != len(expected)
    or any(abs(a - b) > 1e-6 for a, b in zip(speeds, expected, strict=False))
  ):
    raise ValueError(
      f"{path}: expected the recorded stride family of {name!r} at "
      f"{', '.join(f'{s:.3f}' for s in expected)} m/s; found {motion.name!r} at "
      f"{', '.join(f'{s:.3f}' for s in speeds) or 'one cycle'}"
    )
  return motion


def _builtin_cycle(params, speed, name, generate):
  """One tabulated cycle of a built-in at `speed`: its shipped clip's, or generated."""
  nominal = abs(speed - params.speed) < 1e-9
  path = clip_path(name, None if nominal else speed)
  if not generate and os.path.exists(path):
    return load_clip(path)
  cycle = params if nominal else dataclasses.replace(params, speed=speed)
  return Gait(cycle).motion(num_samples(name))


for _name in MOTIONS:
  register(_name, functools.partial(builtin, _name), character=characters.DEFAULT)

from tmt_dmc.motions import biped_gait  # noqa: E402, F401 - registers the biped's motions

__all__ = [
  "FORMAT_VERSION",
  "MOTIONS",
  "RECORDED_MOTIONS",
  "Gait",
  "GaitParameters",
  "Motion",
  "SPEED_RANGE_FACTORS",
  "STRIDE_SPEED_FACTORS",
  "StrideScaledMotion",
  "balance",
  "ballistic_knots",
  "builtin",
  "check_names",
  "check_phase",
  "clip_arrays",
  "clip_path",
  "get",
  "is_clip_path",
  "kinematics",
  "load_clip",
  "motion_from_arrays",
  "names",
  "names_from_flag",
  "num_samples",
  "parameters",
  "register",
  "registry",
  "resolve",
  "save_clip",
  "speed_range",
  "stride_speeds",
  "unregister",
]
