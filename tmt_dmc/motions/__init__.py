"""Motions: the built-in gait cycles of the quadruped, and users' own, in one registry.

`get(name_or_clip_path)` returns a `Motion`: one cycle indexed by phase in [0, 1),
answering joint angles and velocities, the root's height, orientation, velocities and
travel, foot positions and foot contacts at any phases, vectorized. The built-ins
(`MOTIONS`: trot, canter, jump, pace, stand, sit, and walk and pronk for growing a
vocabulary) register themselves; `register(...)` adds a user's (a `.npz` clip or a
generator), `names()` lists what is registered.

- `registry`: `register`, `get`, `names`, `resolve` (names or clip paths).
- `kinematics`: leg forward and inverse kinematics of a character.
- `gait`: the generator (`GaitParameters` -> `Gait` -> `Motion`).
- `library`: the built-ins' parameters.
- `clip`: the `.npz` clip format (`save_clip`, `load_clip`), for bringing your own cycles.
- `export`: `python -m tmt_dmc.motions.export --out_dir=DIR` regenerates `clips/`.
"""

import dataclasses
import functools

from tmt_dmc import characters
from tmt_dmc.motions import kinematics, registry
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


def builtin(name):
  """The named built-in motion of `MOTIONS`, from the generator.

  A motion of `STRIDE_SPEED_FACTORS` is a `StrideScaledMotion`, its strides tabulated
  across its directive range; one of `SPEED_RANGE_FACTORS` has that speed range. The shipped `clips/<name>.npz` hold the nominal cycle's
  samples (a test keeps them in step).

  Raises:
    ValueError: for a name not in `MOTIONS`, listing the built-ins.
  """
  params = parameters(name)
  speeds = stride_speeds(name)
  if not speeds:
    motion = Gait(params).motion(num_samples(name))
    if speed_range(name) is None:
      return motion
    return Motion(
      name, motion.period, motion.samples, character=motion.character, speed_range=speed_range(name)
    )
  cycles = [
    Gait(dataclasses.replace(params, speed=speed)).motion(num_samples(name)) for speed in speeds
  ]
  return StrideScaledMotion(cycles, params.speed, speed_range=speed_range(name))


for _name in MOTIONS:
  register(_name, functools.partial(builtin, _name), character=characters.DEFAULT)

from tmt_dmc.motions import biped_gait  # noqa: E402, F401 - registers the biped's motions

__all__ = [
  "FORMAT_VERSION",
  "MOTIONS",
  "Gait",
  "GaitParameters",
  "Motion",
  "SPEED_RANGE_FACTORS",
  "STRIDE_SPEED_FACTORS",
  "StrideScaledMotion",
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
