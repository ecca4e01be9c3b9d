"""Can the walker produce a reference motion? Its inverse dynamics, phase by phase.

At every phase of a motion's reference, MuJoCo's inverse dynamics (`mj_inverse`, contacts
and constraints off) gives the generalized forces the reference's accelerations need. The
torso's six are not actuated: only the reference's stance feet can supply them, with
ground forces inside the friction cone (a non-negative least-squares fit over a friction
pyramid). What the feet cannot supply is the `residual_force` (N) and `residual_moment`
(N m) on the torso: in the air, anything but a ballistic arc and a constant angular
momentum; on the ground, a push that passes the wrong side of the centre of mass. The
joints' share is the torque they need, against their actuators' limits.

A template can only imitate what the physics allows; where a reference asks for more, a
template learns something else (the early jump templates learned a bound; see
`docs/history.md`). This measures the gap before any training.
"""

import dataclasses

import mujoco
import numpy as np
from scipy import optimize

from tmt_dmc import characters
from tmt_dmc.motions.motion import Motion
from tmt_dmc.sim.env import reference_qpos_qvel
from tmt_dmc.sim.physics import ModelIndex, build_model

GRAVITY = 9.81
# Torso moments are fitted in N m / LEVER_M, so that a moment counts like the force that
# would make it at the hips' distance from the centre of mass.
LEVER_M = 0.2
# Ground-force regularization (relative to the body weight): picks the smallest forces
# among the many that balance a four-foot stance.
REGULARIZATION = 1e-3
# A box sole's corners this close to its lowest one push on the ground (`_contact_points`).
SOLE_TOLERANCE_M = 0.01
JOINT_GROUPS = ("abduction", "hip", "knee")
# The torso's own axes, in the order of the free joint's rotational dofs.
AXES = ("roll", "pitch", "yaw")


@dataclasses.dataclass
class ReferenceDynamics:
  """Per phase (K samples of one cycle) what a motion's reference asks of the walker.

  Attributes:
    motion: the motion's name.
    phase: (K,) phases.
    stance: (K, F) the reference's feet on the ground, in the character's feet order.
    ground_force: (K, F, 3) the fitted ground forces on the feet (world frame, N; a box
      sole's summed over its corners on the ground).
    residual_force: (K,) |force on the torso that no stance foot can supply|, N.
    residual_moment: (K,) |moment on the torso that no stance foot can supply|, N m.
    joint_torque: (K, J) joint torques the reference needs with those ground forces, N m.
    torque_limit: (J,) the actuators' limits, N m.
    weight: the walker's weight, N.
    joint_names: (J,) the character's joints, for the summary's peaks.
    residual_moment_axes: (K, 3) that moment about the torso's own axes (x forward: roll,
      y left: pitch, z up: yaw), N m; its norm is `residual_moment`.
  """

  motion: str
  phase: np.ndarray
  stance: np.ndarray
  ground_force: np.ndarray
  residual_force: np.ndarray
  residual_moment: np.ndarray
  joint_torque: np.ndarray
  torque_limit: np.ndarray
  weight: float
  joint_names: tuple = ()
  residual_moment_axes: np.ndarray = None

  @property
  def torque_ratio(self):
    """(K, 12) |needed joint torque| / its actuator's limit; above 1 it cannot be had."""
    return np.abs(self.joint_torque) / self.torque_limit

  @property
  def at_contact_change(self):
    """(K,) samples next to a foot's touchdown or lift-off. The accelerations there are
    finite differences across a kink of the reference (a landing's velocity step), so
    their residuals measure the sampling, not the motion: the summary leaves them out."""
    change = np.any(self.stance != np.roll(self.stance, 1, axis=0), axis=-1)
    return change | np.roll(change, -1) | np.roll(change, 1)

  def infeasible(self, residual_fraction=0.1):
    """(K,) phases that ask for a torso force or moment the feet cannot give (above
    `residual_fraction` of the weight, a moment counted at `LEVER_M`), or a joint torque
    above its limit; never the samples `at_contact_change`."""
    limit = residual_fraction * self.weight
    return (
      (self.residual_force > limit)
      | (self.residual_moment > limit * LEVER_M)
      | (self.torque_ratio > 1.0).any(axis=-1)
    ) & ~self.at_contact_change

  def summary(self):
    """A dict of the figures that say whether, and where, the reference is out of reach:
    over the stance (some foot down) and the flight apart, `at_contact_change` left out."""
    keep = ~self.at_contact_change
    ratio = self.torque_ratio[keep]
    # Peaks per joint with its side left out of the name: the dog's front_left_hip and
    # front_right_hip are "front_hip", the biped's left_knee and right_knee "knee".
    peaks = {}
    for j, joint in enumerate(self.joint_names):
      group = joint.replace("_left", "").replace("_right", "").replace("left_", "")
      group = group.replace("right_", "")
      peaks[group] = max(peaks.get(group, -np.inf), float(ratio[:, j].max()))
    force = self.residual_force / self.weight
    out = {"motion": self.motion, "weight_n": float(self.weight)}
    for part, where in (
      ("stance", self.stance.any(axis=-1)),
      ("flight", ~self.stance.any(axis=-1)),
    ):
      chosen = where & keep
      if not chosen.any():
        out[f"{part}_residual_force_per_weight"] = None
        out[f"{part}_residual_moment_nm"] = None
        continue
      out[f"{part}_residual_force_per_weight"] = {
        "mean": float(force[chosen].mean()),
        "peak": float(force[chosen].max()),
      }
      out[f"{part}_residual_moment_nm"] = {
        "mean": float(self.residual_moment[chosen].mean()),
        "peak": float(self.residual_moment[chosen].max()),
      }
      if self.residual_moment_axes is not None:
        axes = np.abs(self.residual_moment_axes[chosen]).mean(axis=0)
        out[f"{part}_residual_moment_by_axis_nm"] = dict(zip(AXES, map(float, axes), strict=True))
    bad = self.infeasible()
    out.update(
      peak_torque_ratio=peaks,
      infeasible_fraction=float(bad.mean()),
      infeasible_phases=_runs(self.phase, bad),
      by_support=self.by_support(),
    )
    return out

  def by_support(self):
    """{feet down: figures} over the phases with that many feet on the ground (0: the
    flights), `at_contact_change` left out: the share of the cycle, the mean residual
    force per weight, the mean |residual moment| about each torso axis (N m) and the
    peak |torque| / limit. Where a reference asks what its feet cannot give tells what to
    fix: a single support that one foot cannot carry, a flight that turns."""
    keep = ~self.at_contact_change
    down = self.stance.sum(axis=-1)
    out = {}
    for count in sorted(set(down[keep].tolist())):
      chosen = keep & (down == count)
      figures = {
        "fraction": float(chosen.mean()),
        "residual_force_per_weight": float((self.residual_force[chosen] / self.weight).mean()),
        "peak_torque_ratio": float(self.torque_ratio[chosen].max()),
      }
      if self.residual_moment_axes is not None:
        axes = np.abs(self.residual_moment_axes[chosen]).mean(axis=0)
        figures["residual_moment_by_axis_nm"] = dict(zip(AXES, map(float, axes), strict=True))
      out[int(count)] = figures
    return out


def _runs(phase, flags):
  """[[start, end), ...] phase intervals where `flags` holds."""
  runs, start = [], None
  step = phase[1] - phase[0] if len(phase) > 1 else 1.0
  for p, flag in zip(phase, flags, strict=True):
    if flag and start is None:
      start = p
    elif not flag and start is not None:
      runs.append([round(float(start), 4), round(float(p), 4)])
      start = None
  if start is not None:
    runs.append([round(float(start), 4), round(float(phase[-1] + step), 4)])
  return runs


def _friction_pyramid(mu):
  """(3, 4) unit edges of a four-sided friction pyramid with coefficient `mu`."""
  edges = np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]], dtype=np.float64)
  return (edges / np.linalg.norm(edges, axis=1, keepdims=True)).T


def _supported_by_stance(model, data, stance, contact, root, joints):
  """At one reference state (in `data`): the stance feet's ground forces (F, 3), the torso
  force and moment they leave unsupplied (6,), and the joint torques (J,)."""
  feet, foot_bodies, pyramid, weight = contact
  mujoco.mj_inverse(model, data)
  needed = data.qfrc_inverse.copy()
  down = np.flatnonzero(stance)
  jacp = np.zeros((3, model.nv))
  jacobians, owners = [], []
  for leg in down:
    for point in _contact_points(model, data, feet[leg]):
      mujoco.mj_jac(model, data, jacp, None, point, foot_bodies[leg])
      jacobians.append(jacp.copy())
      owners.append(leg)
  scale = np.concatenate([np.ones(3), np.full(3, 1.0 / LEVER_M)])
  target = scale * needed[root]
  if down.size:
    columns = np.concatenate([(scale[:, None] * jac[:, root].T) @ pyramid for jac in jacobians], 1)
    regular = np.sqrt(REGULARIZATION) * np.eye(columns.shape[1])
    # In units of the weight, so that the regularization is scale-free.
    weights, _ = optimize.nnls(
      np.vstack([columns, regular]),
      np.concatenate([target / weight, np.zeros(columns.shape[1])]),
    )
    forces = (pyramid @ weights.reshape(len(jacobians), 4).T).T * weight
    supplied = columns @ weights * weight
  else:
    forces, supplied = np.zeros((0, 3)), np.zeros(6)
  ground = np.zeros((len(feet), 3))
  joint = needed[joints].copy()
  for leg, jac, force in zip(owners, jacobians, forces, strict=True):
    ground[leg] += force
    joint -= jac[:, joints].T @ force
  return ground, (target - supplied) / scale, joint


def _contact_points(model, data, geom):
  """Where a stance foot can push, in the world: a sphere's lowest point; a box sole's
  corners within `SOLE_TOLERANCE_M` of its lowest (the whole sole when flat, the heel or
  toe edge when rolling), so that the centre of pressure can move over the sole."""
  centre = data.geom_xpos[geom]
  if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
    return [centre - np.array([0.0, 0.0, float(model.geom_size[geom, 0])])]
  half = model.geom_size[geom]
  rotation = data.geom_xmat[geom].reshape(3, 3)
  signs = np.array([[sx, sy, -1.0] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
  corners = centre + (signs * half) @ rotation.T
  lowest = corners[:, 2].min()
  return list(corners[corners[:, 2] <= lowest + SOLE_TOLERANCE_M])


def reference_dynamics(motion, samples=200):
  """The `ReferenceDynamics` of `motion` (a `Motion`) at `samples` phases of its cycle."""
  if not isinstance(motion, Motion):
    raise TypeError(f"expected a tmt_dmc.motions.Motion, got {type(motion).__name__}")
  samples = int(samples)
  if samples < 4:
    raise ValueError(f"samples must be at least 4, got {samples}")
  character = characters.get(motion.character)
  mjcf_physics, walker, _ = build_model(character=character)
  model = mjcf_physics.model.ptr
  model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
  data = mujoco.MjData(model)
  index = ModelIndex.from_physics(mjcf_physics, walker, character)
  prefix = walker.mjcf_model.model
  feet = [model.geom(f"{prefix}/{geom}").id for geom in character.foot_geoms]
  foot_bodies = [int(model.geom_bodyid[g]) for g in feet]
  planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
  # MuJoCo takes the larger of the two geoms' sliding frictions for a contact.
  mu = max(float(model.geom_friction[feet, 0].min()), float(model.geom_friction[planes, 0].max()))
  pyramid = _friction_pyramid(mu)
  mass = float(model.body_subtreemass[index.torso_body])
  weight = mass * GRAVITY
  root, joints = np.arange(index.root_qvel.start, index.root_qvel.stop), index.joint_qvel

  phase = np.arange(samples) / samples
  dt = motion.period / samples
  qpos, qvel = reference_qpos_qvel(motion, phase, 0.0, index, model.qpos0, model.nv)
  _, ahead = reference_qpos_qvel(
    motion, (phase + 1.0 / samples) % 1.0, 0.0, index, model.qpos0, model.nv
  )
  _, behind = reference_qpos_qvel(
    motion, (phase - 1.0 / samples) % 1.0, 0.0, index, model.qpos0, model.nv
  )
  qacc = (ahead - behind) / (2.0 * dt)
  stance = motion.foot_contacts(phase)

  ground = np.zeros((samples, len(feet), 3))
  residual_force = np.zeros(samples)
  residual_moment = np.zeros((samples, 3))
  torque = np.zeros((samples, len(joints)))
  contact = (feet, foot_bodies, pyramid, weight)
  for k in range(samples):
    data.qpos[:], data.qvel[:], data.qacc[:] = qpos[k], qvel[k], qacc[k]
    ground[k], miss, torque[k] = _supported_by_stance(model, data, stance[k], contact, root, joints)
    residual_force[k] = np.linalg.norm(miss[:3])
    residual_moment[k] = miss[3:]  # the free joint's rotational dofs: the torso's axes
  limit = np.abs(model.actuator_forcerange[index.actuators, 1])
  return ReferenceDynamics(
    motion=motion.name,
    phase=phase,
    stance=stance,
    ground_force=ground,
    residual_force=residual_force,
    residual_moment=np.linalg.norm(residual_moment, axis=-1),
    residual_moment_axes=residual_moment,
    joint_torque=torque,
    torque_limit=limit,
    weight=weight,
    joint_names=character.joint_names,
  )
