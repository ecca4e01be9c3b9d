"""The motion vocabulary: procedurally generated gait cycles of the quadruped.

`get(name)` returns a `Motion` of `MOTIONS` (trot, canter, jump, pace, stand, sit): one
cycle indexed by phase in [0, 1), answering joint angles and velocities, the root's
height, orientation, velocities and travel, foot positions and foot contacts at any
phases, vectorized.

- `kinematics`: analytic leg forward and inverse kinematics.
- `gait`: the generator (`GaitParameters` -> `Gait` -> `Motion`).
- `library`: the vocabulary's parameters.
- `clip`: the `.npz` clip format (`save_clip`, `load_clip`), for bringing your own cycles.
- `export`: `python -m tmt_dmc.motions.export --out_dir=DIR` regenerates `clips/`.
"""

import dataclasses
import functools

from tmt_dmc.motions import kinematics
from tmt_dmc.motions.clip import FORMAT_VERSION, clip_path, load_clip, save_clip
from tmt_dmc.motions.gait import Gait, GaitParameters, ballistic_knots
from tmt_dmc.motions.library import (
  MOTIONS,
  STRIDE_SPEED_FACTORS,
  num_samples,
  parameters,
  stride_speeds,
)
from tmt_dmc.motions.motion import Motion, StrideScaledMotion, check_phase


@functools.cache
def get(name):
  """The named motion of `MOTIONS`, from the generator (cached: a `Motion` is read-only).

  A motion of `STRIDE_SPEED_FACTORS` is a `StrideScaledMotion`, its strides tabulated
  across its directive range. The shipped `clips/<name>.npz` hold the nominal cycle's
  samples (a test keeps them in step).

  Raises:
    ValueError: for a name not in `MOTIONS`, listing the valid names.
  """
  params = parameters(name)
  speeds = stride_speeds(name)
  if not speeds:
    return Gait(params).motion(num_samples(name))
  cycles = [
    Gait(dataclasses.replace(params, speed=speed)).motion(num_samples(name)) for speed in speeds
  ]
  return StrideScaledMotion(cycles, params.speed)


__all__ = [
  "FORMAT_VERSION",
  "MOTIONS",
  "Gait",
  "GaitParameters",
  "Motion",
  "STRIDE_SPEED_FACTORS",
  "StrideScaledMotion",
  "ballistic_knots",
  "check_phase",
  "clip_path",
  "get",
  "kinematics",
  "load_clip",
  "num_samples",
  "parameters",
  "save_clip",
  "stride_speeds",
]
