"""The whole body's centre of mass along a procedural cycle, and the root's correction that
keeps it on the planned path.

A generator plans its root (the torso or pelvis) on a path: forward at the stride's speed,
a ballistic arc in a flight. The swinging limbs move the whole body's centre of mass off
that path, and in a flight nothing can push it back: the reference asks the air for a
force. `CentreOfMassBalance` moves the root against the limbs instead, so that the centre
of mass keeps the planned path (less its mean offset from the root) and the root carries
the difference. Both the biped's `BipedGait` and the quadruped's `Gait` (with
`balance_com`) use it.
"""

import functools

import mujoco
import numpy as np
from dm_control import mjcf

from tmt_dmc import characters
from tmt_dmc.characters.biped_legs import rotation_y


@functools.cache
def mass_model(character):
  """(MjModel, MjData, joint qpos addresses, root body id) of the character's walker alone,
  its root fixed at the origin: for the centre of mass of a pose."""
  walker = characters.get(character).walker()
  physics = mjcf.Physics.from_mjcf_model(walker.mjcf_model)
  addresses = np.asarray(physics.bind(walker.observable_joints).qposadr)
  root = int(physics.bind(walker.root_body).element_id)
  model = physics.model.ptr
  return model, mujoco.MjData(model), addresses, root


def centre_of_mass_offsets(character, poses):
  """(K, 3) the whole body's centre of mass in the root's frame, for (K, J) joint angles."""
  model, data, addresses, root = mass_model(character)
  offsets = np.empty((len(poses), 3))
  for k, pose in enumerate(poses):
    data.qpos[addresses] = pose
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    offsets[k] = data.subtree_com[root]
  return offsets


class CentreOfMassBalance:
  """The root's correction over phase: the centre of mass's offset from the root, less its
  mean, in the world, as a periodic table of values and slopes (`__call__` interpolates).

  The offset depends on the pose, and the pose on the corrected root (the feet are placed
  in the world): `fit` runs a few fixed-point rounds, each tabulating the offset of the
  gait's current poses. Before the first round the correction is zero.
  """

  def __init__(self, table=2048):
    self.values = np.zeros((table, 3))
    self.slopes = np.zeros((table, 3))

  def fit(self, character, joint_angles, root_pitch, samples=600, harmonics=80, iterations=5):
    """Fits the table to `joint_angles(phase)` and `root_pitch(phase)` (the gait's, which
    read this correction); the offsets are kept as a Fourier series of `harmonics` terms,
    fitted to `samples` phases. A few rounds converge to a millimetre."""
    phase = np.arange(samples) / samples
    order = np.arange(1, harmonics + 1)
    grid = np.arange(len(self.values)) / len(self.values)
    for _ in range(iterations):
      offsets = centre_of_mass_offsets(character, joint_angles(phase))
      world = np.einsum("kij,kj->ki", rotation_y(root_pitch(phase)), offsets)
      deviation = world - world.mean(axis=0)
      angle = 2.0 * np.pi * order[:, None] * phase[None, :]  # (H, K)
      cosine = 2.0 / samples * np.cos(angle) @ deviation
      sine = 2.0 / samples * np.sin(angle) @ deviation
      at = 2.0 * np.pi * grid[:, None] * order[None, :]  # (table, H)
      rate = 2.0 * np.pi * order[None, :]
      self.values = np.cos(at) @ cosine + np.sin(at) @ sine
      self.slopes = (rate * -np.sin(at)) @ cosine + (rate * np.cos(at)) @ sine
    return self

  def __call__(self, phase):
    """(..., 3) the correction at `phase` (any real phase; the cycle repeats)."""
    phase = np.asarray(phase, dtype=np.float64)
    values, slopes = self.values, self.slopes
    count = len(values)
    # Cubic Hermite between the series' exact values and slopes on a fine periodic grid:
    # the series itself costs 80 sines and cosines a phase.
    where = np.mod(phase, 1.0) * count
    index = np.minimum(np.floor(where).astype(np.int64), count - 1)
    t = (where - index)[..., None]
    after = (index + 1) % count
    t2, t3 = t * t, t * t * t
    width = 1.0 / count
    return (
      (2 * t3 - 3 * t2 + 1) * values[index]
      + (t3 - 2 * t2 + t) * width * slopes[index]
      + (-2 * t3 + 3 * t2) * values[after]
      + (t3 - t2) * width * slopes[after]
    )
