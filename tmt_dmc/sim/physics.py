"""N copies of one compiled MuJoCo model, stepped together by `mujoco.rollout` threads.

One model, two runners: the model stepped here is the very `MjModel` that a Composer
arena with the walker compiles to (`build_model`), so the batched runner and the
Composer environment simulate the same thing. Each call steps every world through one
control period in one threaded C call with the GIL released; the policy then runs once
for the whole batch.
"""

import dataclasses

import mujoco
import mujoco.rollout
import numpy as np
from dm_control import mjcf
from dm_control.locomotion.arenas import floors

from tmt_dmc import characters

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL.value | mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
# A world whose joint speeds pass this is exploding even if still finite.
MAX_ABS_QVEL = 1e3


def build_model(arena=None, walker=None, character=characters.DEFAULT):
  """Compiles `walker` (a new walker of `character` by default) on `arena` (a Floor by
  default).

  Returns (mjcf.Physics, walker, arena). The physics' raw `MjModel` is
  `physics.model.ptr`.
  """
  arena = arena if arena is not None else floors.Floor()
  walker = walker if walker is not None else characters.get(character).walker()
  arena.add_free_entity(walker)
  physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
  return physics, walker, arena


@dataclasses.dataclass(frozen=True)
class ModelIndex:
  """Where the walker's quantities sit in qpos, qvel, sensordata and the body list."""

  root_qpos: slice  # free joint: position (3) and quaternion (4)
  root_qvel: slice  # free joint: linear velocity (world frame, 3), angular (body frame, 3)
  joint_qpos: np.ndarray  # the actuated hinge joints, in the character's joint order
  joint_qvel: np.ndarray
  actuators: np.ndarray  # actuator ids in joint order
  torso_body: int
  foot_touch: np.ndarray  # sensordata indices, one per foot
  fall_touch: np.ndarray  # sensordata indices of the non-foot touch sensors
  actuator_force: np.ndarray  # sensordata indices of the actuator torques, joint order
  ctrl_low: np.ndarray
  ctrl_high: np.ndarray

  @classmethod
  def from_physics(cls, physics, walker, character=characters.DEFAULT):
    joints = physics.bind(walker.observable_joints)
    root_joint = physics.bind(mjcf.get_frame_freejoint(walker.mjcf_model))
    qpos0, qvel0 = int(root_joint.qposadr), int(root_joint.dofadr)
    actuators = physics.bind(walker.actuators)
    joint_names = characters.get(character).joint_names
    expected = [f"{walker.mjcf_model.model}/{n}" for n in joint_names]
    names = [physics.model.id2name(int(i), "joint") for i in joints.element_id]
    if names != expected:
      raise ValueError(f"walker joints are {names}, expected {expected}")

    def sensor_adr(sensors):
      return np.asarray(physics.bind(sensors).adr, dtype=np.int64).reshape(-1)

    return cls(
      root_qpos=slice(qpos0, qpos0 + 7),
      root_qvel=slice(qvel0, qvel0 + 6),
      joint_qpos=np.asarray(joints.qposadr, dtype=np.int64),
      joint_qvel=np.asarray(joints.dofadr, dtype=np.int64),
      actuators=np.asarray(actuators.element_id, dtype=np.int64),
      torso_body=int(physics.bind(walker.root_body).element_id),
      foot_touch=sensor_adr(walker.foot_touch_sensors),
      fall_touch=sensor_adr(walker.fall_touch_sensors),
      actuator_force=sensor_adr(walker.actuator_force_sensors),
      ctrl_low=np.asarray(actuators.ctrlrange[:, 0], dtype=np.float64),
      ctrl_high=np.asarray(actuators.ctrlrange[:, 1], dtype=np.float64),
    )


class BatchedPhysics:
  """`num_worlds` states of one model, stepped a control period at a time.

  States are MuJoCo's full physics state (`mjSTATE_FULLPHYSICS`: time, qpos, qvel,
  act, ...), so a state captured with `get_state` and restored with `set_state` is
  exact, actuator activations included.
  """

  def __init__(self, model, num_worlds, substeps, num_threads=None):
    if int(num_worlds) < 1:
      raise ValueError(f"num_worlds must be at least 1, got {num_worlds}")
    if int(substeps) < 1:
      raise ValueError(f"substeps must be at least 1, got {substeps}")
    self.model = model
    self.num_worlds = int(num_worlds)
    self.substeps = int(substeps)
    self.num_threads = int(num_threads or 1)
    self.state_size = mujoco.mj_stateSize(model, STATE_SPEC)
    self._nq, self._nv, self._nu = model.nq, model.nv, model.nu
    self._datas = [mujoco.MjData(model) for _ in range(max(1, self.num_threads))]
    # With skip_checks, rollout takes one model per world (the same object, not copies).
    self._models = [model] * self.num_worlds
    self._scratch = mujoco.MjData(model)
    # Threads only pay off with enough worlds; with one thread the call runs inline.
    self._rollout = mujoco.rollout.Rollout(nthread=self.num_threads if self.num_threads > 1 else 0)
    self.state = np.zeros((self.num_worlds, self.state_size))
    self.sensordata = np.zeros((self.num_worlds, model.nsensordata))
    self._control = np.zeros((self.num_worlds, self.substeps, self._nu + 6 * model.nbody))
    self._state_out = np.zeros((self.num_worlds, self.substeps, self.state_size))
    self._sensor_out = np.zeros((self.num_worlds, self.substeps, model.nsensordata))
    # The state's layout (mjSTATE_FULLPHYSICS) starts with time, qpos, qvel; the rest
    # (act, history, plugin state) comes from a freshly reset MjData.
    self._template_state = self.state_from(model.qpos0, np.zeros(self._nv))
    self.state[:] = self._template_state
    self._qpos_slice = slice(1, 1 + self._nq)
    self._qvel_slice = slice(1 + self._nq, 1 + self._nq + self._nv)

  def close(self):
    if self._rollout is not None:
      self._rollout.close()
      self._rollout = None

  def __del__(self):
    try:
      self.close()
    except Exception:  # noqa: BLE001 - interpreter shutdown
      pass

  @property
  def qpos(self):
    return self.state[:, self._qpos_slice]

  @property
  def qvel(self):
    return self.state[:, self._qvel_slice]

  @property
  def time(self):
    return self.state[:, 0]

  def state_from(self, qpos, qvel, act=None):
    """A full physics state vector from qpos and qvel (and act), via a scratch MjData."""
    data = self._scratch
    mujoco.mj_resetData(self.model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    if act is not None:
      data.act[:] = act
    state = np.empty(self.state_size)
    mujoco.mj_getState(self.model, data, state, STATE_SPEC)
    return state

  def states_from(self, qpos, qvel):
    """Full physics states (k, state_size) from qpos (k, nq) and qvel (k, nv), at time 0."""
    states = np.repeat(self._template_state[None], len(qpos), axis=0)
    states[:, self._qpos_slice] = qpos
    states[:, self._qvel_slice] = qvel
    return states

  def get_state(self, worlds=None):
    """Copies of the states of `worlds` (all by default), shape (k, state_size)."""
    return self.state.copy() if worlds is None else self.state[worlds].copy()

  def set_state(self, states, worlds=None):
    """Sets `worlds` (all by default) to `states` and recomputes their sensors."""
    states = np.asarray(states, dtype=np.float64)
    index = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds).reshape(-1)
    if index.dtype == bool:
      index = np.flatnonzero(index)
    states = states.reshape(-1, states.shape[-1]) if states.ndim else states
    if states.shape[-1] != self.state_size:
      raise ValueError(
        f"a physics state has {self.state_size} numbers (mjSTATE_FULLPHYSICS of this "
        f"model), got an array of shape {states.shape}"
      )
    if states.shape[0] not in (1, len(index)):
      raise ValueError(f"got {states.shape[0]} states for {len(index)} worlds")
    states = np.broadcast_to(states, (len(index), self.state_size))
    if not np.all(np.isfinite(states)):
      raise ValueError("physics states must be finite")
    self.state[index] = states
    self._refresh_sensors(index)

  def _refresh_sensors(self, index):
    data = self._scratch
    for i in index:
      mujoco.mj_setState(self.model, data, self.state[i], STATE_SPEC)
      mujoco.mj_forward(self.model, data)
      self.sensordata[i] = data.sensordata

  def step(self, ctrl, xfrc_applied=None):
    """Steps every world `substeps` physics steps under constant `ctrl`.

    Args:
      ctrl: (num_worlds, nu) actuator controls.
      xfrc_applied: optional (num_worlds, nbody, 6) external wrench per body (world
        frame force then torque), held over the control period.

    Returns:
      (sensordata_all_substeps, diverged): sensordata of every substep, shape
      (num_worlds, substeps, nsensordata), and a boolean mask of worlds whose physics
      diverged (non-finite state, exploding velocity, or MuJoCo's own reset on an
      instability). Diverged worlds keep their last good state; the caller resets them.
    """
    self._control[:, :, : self._nu] = ctrl[:, None, :]
    if xfrc_applied is None:
      self._control[:, :, self._nu :] = 0.0
    else:
      self._control[:, :, self._nu :] = xfrc_applied.reshape(self.num_worlds, 1, -1)
    self._rollout.rollout(
      self._models,
      self._datas,
      self.state,
      self._control,
      control_spec=_CONTROL_SPEC,
      skip_checks=True,
      nstep=self.substeps,
      state=self._state_out,
      sensordata=self._sensor_out,
    )
    final = self._state_out[:, -1]
    finite = np.all(np.isfinite(final), axis=1)
    qvel = np.abs(final[:, self._qvel_slice])
    exploding = ~finite | (np.nan_to_num(qvel, nan=np.inf).max(axis=1) > MAX_ABS_QVEL)
    # mj_step resets a world to qpos0 and time 0 on a bad acceleration: time runs back.
    reset_by_mujoco = np.nan_to_num(final[:, 0], nan=0.0) < self.state[:, 0] + 0.5 * (
      self.substeps * self.model.opt.timestep
    )
    diverged = exploding | reset_by_mujoco
    good = ~diverged
    self.state[good] = final[good]
    self.sensordata[good] = self._sensor_out[good, -1]
    return self._sensor_out, diverged
