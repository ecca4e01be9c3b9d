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

import functools

from tmt_dmc.motions import kinematics
from tmt_dmc.motions.clip import FORMAT_VERSION, clip_path, load_clip, save_clip
from tmt_dmc.motions.gait import Gait, GaitParameters, ballistic_knots
from tmt_dmc.motions.library import MOTIONS, num_samples, parameters
from tmt_dmc.motions.motion import Motion, check_phase


@functools.cache
def get(name):
  """The named motion of `MOTIONS`, from the generator (cached: a `Motion` is read-only).

  The shipped `clips/<name>.npz` hold the same samples (a test keeps them in step).

  Raises:
    ValueError: for a name not in `MOTIONS`, listing the valid names.
  """
  return Gait(parameters(name)).motion(num_samples(name))


__all__ = [
  "FORMAT_VERSION",
  "MOTIONS",
  "Gait",
  "GaitParameters",
  "Motion",
  "ballistic_knots",
  "check_phase",
  "clip_path",
  "get",
  "kinematics",
  "load_clip",
  "num_samples",
  "parameters",
  "save_clip",
]
