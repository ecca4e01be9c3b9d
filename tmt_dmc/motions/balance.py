"""The whole body's centre of mass along a procedural cycle, and the root's correction that
keeps it on the planned path.

A generator plans its root (the torso or pelvis) on a path: forward at the stride's speed,
a ballistic arc in a flight. The swinging limbs move the whole body's centre of mass off
that path, and in a flight nothing can push it back: the reference asks the air for a
force. `CentreOfMassBalance` moves the root against the limbs instead, so that the centre
of mass keeps the planned path (less its mean offset from the root) and the root carries
the difference. Both the biped's `BipedGait` and the quadruped's `Gait` (with
`balance_com`) use it.

The centre of mass is half of what a flight asks: the swinging limbs also turn the body,
and in the air nothing can apply the moment that the planned pitch would need.
`PitchBalance` turns the root against the limbs so that, through each flight, the whole
body's angular momentum about its centre of mass (about the pitch axis) stays what it was
at takeoff; over each stance the ground brings the correction back to zero.
"""

import functools

import mujoco
import numpy as np
from dm_control import mjcf

from tmt_dmc import characters
from tmt_dmc.characters.biped_legs import rotation_y


@functools.cache
def mass_model(character):
  """(MjModel, MjData, joint qpos addresses, root body id, joint dof addresses) of the
  character's walker alone, its root fixed at the origin: for the centre of mass of a pose."""
  walker = characters.get(character).walker()
  physics = mjcf.Physics.from_mjcf_model(walker.mjcf_model)
  joints = physics.bind(walker.observable_joints)
  addresses = np.asarray(joints.qposadr)
  root = int(physics.bind(walker.root_body).element_id)
  model = physics.model.ptr
  return model, mujoco.MjData(model), addresses, root, np.asarray(joints.dofadr)


def centre_of_mass_offsets(character, poses):
  """(K, 3) the whole body's centre of mass in the root's frame, for (K, J) joint angles."""
  model, data, addresses, root, _ = mass_model(character)
  offsets = np.empty((len(poses), 3))
  for k, pose in enumerate(poses):
    data.qpos[addresses] = pose
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    offsets[k] = data.subtree_com[root]
  return offsets


def pitch_momentum(character, poses, joint_rates):
  """(K,), (K,) for (K, J) joint angles and rates (rad/s): the whole body's angular
  momentum about its centre of mass around the root's pitch axis from the joints' motion
  alone, N m s, and the body's pitch inertia about its centre of mass, kg m^2 (what a pitch
  rate of 1 rad/s adds to that momentum)."""
  model, data, addresses, root, dofs = mass_model(character)
  momentum, inertia = np.empty(len(poses)), np.empty(len(poses))
  bodies = slice(root, model.nbody)  # the root's subtree: the walker alone
  for k, (pose, rates) in enumerate(zip(poses, joint_rates, strict=True)):
    data.qpos[addresses] = pose
    data.qvel[:] = 0.0
    data.qvel[dofs] = rates
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)
    mujoco.mj_subtreeVel(model, data)
    momentum[k] = data.subtree_angmom[root][1]
    frames = data.ximat[bodies].reshape(-1, 3, 3)
    own = np.einsum("bj,bj->b", frames[:, 1, :] ** 2, model.body_inertia[bodies])
    arm = data.xipos[bodies] - data.subtree_com[root]
    inertia[k] = np.sum(own + model.body_mass[bodies] * (arm[:, 0] ** 2 + arm[:, 2] ** 2))
  return momentum, inertia


class PeriodicTable:
  """A periodic function of phase, (table, width) values and slopes on a uniform grid
  between which `__call__` interpolates (cubic Hermite); zero until set."""

  def __init__(self, width, table=2048):
    self.values = np.zeros((table, width))
    self.slopes = np.zeros((table, width))

  def set_series(self, deviation, harmonics):
    """Tabulates the Fourier series of `harmonics` terms (no constant) fitted to (K, width)
    values at the K uniform phases k / K, and its derivative in phase."""
    samples = len(deviation)
    phase = np.arange(samples) / samples
    order = np.arange(1, harmonics + 1)
    grid = np.arange(len(self.values)) / len(self.values)
    angle = 2.0 * np.pi * order[:, None] * phase[None, :]  # (H, K)
    cosine = 2.0 / samples * np.cos(angle) @ deviation
    sine = 2.0 / samples * np.sin(angle) @ deviation
    at = 2.0 * np.pi * grid[:, None] * order[None, :]  # (table, H)
    rate = 2.0 * np.pi * order[None, :]
    self.values = np.cos(at) @ cosine + np.sin(at) @ sine
    self.slopes = (rate * -np.sin(at)) @ cosine + (rate * np.cos(at)) @ sine

  def __call__(self, phase):
    """(..., width) the function at `phase` (any real phase; the cycle repeats)."""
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


class CentreOfMassBalance(PeriodicTable):
  """The root's correction over phase: the centre of mass's offset from the root, less its
  mean, in the world (`__call__` gives (..., 3)).

  The offset depends on the pose, and the pose on the corrected root (the feet are placed
  in the world): `fit` runs a few fixed-point rounds, each tabulating the offset of the
  gait's current poses. Before the first round the correction is zero.
  """

  def __init__(self, table=2048):
    super().__init__(3, table)

  def fit(self, character, joint_angles, root_pitch, samples=600, harmonics=80, iterations=5):
    """Fits the table to `joint_angles(phase)` and `root_pitch(phase)` (the gait's, which
    read this correction); the offsets are kept as a Fourier series of `harmonics` terms,
    fitted to `samples` phases. A few rounds converge to a millimetre."""
    phase = np.arange(samples) / samples
    for _ in range(iterations):
      offsets = centre_of_mass_offsets(character, joint_angles(phase))
      world = np.einsum("kij,kj->ki", rotation_y(root_pitch(phase)), offsets)
      self.set_series(world - world.mean(axis=0), harmonics)
    return self


def _runs(flags):
  """[(first, last)] index pairs of the cyclic runs of True in `flags` (last may wrap)."""
  count = len(flags)
  starts = [i for i in range(count) if flags[i] and not flags[i - 1]]
  runs = []
  for start in starts:
    end = start
    while flags[(end + 1) % count] and (end + 1) % count != start:
      end += 1
    runs.append((start, end))
  return runs


class PitchBalance(PeriodicTable):
  """The root's pitch correction over phase, radians (`__call__` gives (..., 1)).

  Through each flight (no foot down) the corrected pitch rate keeps the whole body's
  angular momentum about its centre of mass constant, at the value for which the flight
  ends at the planned pitch; over the stance that follows, a cubic brings the correction
  and its rate from the landing's to the next takeoff's (zero and that flight's rate). A
  cycle without a flight is left uncorrected.

  With `whole_cycle`, the momentum is held constant over the whole cycle, stance too (at
  the value for which the cycle ends at the planned pitch): the stance foot's force then
  has no moment about the centre of mass to supply, so its line of action passes through
  the centre of mass, as a runner's does, instead of far behind the knee.
  """

  def __init__(self, table=2048, whole_cycle=False):
    super().__init__(1, table)
    self.whole_cycle = bool(whole_cycle)

  def fit(self, gait, samples=600, harmonics=80, iterations=5):
    """Fits the table to `gait` (its `character`, `period`, `foot_contacts`,
    `joint_angles` and `root_pitch`, which read this correction): a few fixed-point
    rounds, as the pose depends on the pitch through the feet placed in the world."""
    phase = np.arange(samples) / samples
    airborne = ~np.any(gait.foot_contacts(phase), axis=-1)
    if self.whole_cycle:
      airborne[:] = True  # as if in the air: no moment about the centre of mass
    if not airborne.any():
      return self
    step = 1e-4  # phase, for the central differences
    rate = 1.0 / (2.0 * step * gait.period)
    for _ in range(iterations):
      angles = gait.joint_angles(phase)
      joint_rates = (gait.joint_angles(phase + step) - gait.joint_angles(phase - step)) * rate
      ahead = gait.root_pitch(phase + step) - self(phase + step)[:, 0]
      behind = gait.root_pitch(phase - step) - self(phase - step)[:, 0]
      momentum, inertia = pitch_momentum(gait.character.name, angles, joint_rates)
      uncorrected = momentum + inertia * (ahead - behind) * rate
      correction = _flight_corrections(uncorrected, inertia, airborne, gait.period / samples)
      mean = correction.mean()
      self.set_series((correction - mean)[:, None], harmonics)
      self.values = self.values + mean
    return self


def _flight_corrections(momentum, inertia, airborne, dt):
  """(K,) the pitch correction at K uniform phases: through each flight, the rate that
  adds to `momentum` (the uncorrected, N m s) a constant total, the one that turns the
  body no net angle; through each stance, the cubic between the landing's angle and rate
  and the next takeoff's."""
  count = len(momentum)
  angle, slope = np.zeros(count), np.zeros(count)
  flights = [(0, count - 1)] if np.all(airborne) else _runs(airborne)
  for first, last in flights:
    index = np.arange(first, first + (last - first) % count + 1) % count
    weight = np.full(len(index), dt)
    weight[[0, -1]] *= 0.5  # the trapezoid rule
    total = np.sum(weight * momentum[index] / inertia[index]) / np.sum(weight / inertia[index])
    slope[index] = (total - momentum[index]) / inertia[index]
    steps = 0.5 * (slope[index][1:] + slope[index][:-1]) * dt
    angle[index] = np.concatenate([[0.0], np.cumsum(steps)])
  for k, (_, last) in enumerate(flights):
    takeoff = flights[(k + 1) % len(flights)][0]
    span = (takeoff - last) % count or count
    t = np.arange(span + 1) / span
    duration = span * dt
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    index = (last + np.arange(span + 1)) % count
    angle[index] = (
      h00 * angle[last]
      + h10 * duration * slope[last]
      + h01 * angle[takeoff]
      + h11 * duration * slope[takeoff]
    )
  return angle
