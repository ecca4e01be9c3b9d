"""A template's training settings (`PPOConfig`) and how one run is carried out (`RunConfig`).

`python -m tmt_dmc.templates.train` derives its flags from both (`tmt_dmc.config`). A
checkpoint stores `PPOConfig.to_dict()` as its `config`, and reads it back, from any
version, through `PPOConfig.from_dict`: a key it lacks (a setting added after it was
trained) takes the default, which is what training did before the setting existed.
"""

import dataclasses
import typing

from tmt_dmc import config as settings
from tmt_dmc.sim import observations
from tmt_dmc.sim.env import EnvConfig
from tmt_dmc.templates import networks

Backend = typing.Literal["local", "multiprocess", "ray"]
BACKENDS = typing.get_args(Backend)
Collection = typing.Literal["lean", "pipelined", "torchrl"]
Activation = typing.Literal["elu", "tanh", "relu"]  # `networks.ACTIVATIONS`
COLLECTIONS = typing.get_args(Collection)

# The settings of PPO itself, which `ppo.optimize` reads from any run's config (the
# templates' and the trained baselines').
PPO_KEYS = (
  "seed",
  "num_worlds",
  "steps_per_batch",
  "epochs",
  "minibatch",
  "learning_rate",
  "gamma",
  "lmbda",
  "clip_epsilon",
  "entropy_coef",
)


# Keys that checkpoints once stored under another name (old key -> field) or that no longer
# mean anything (old key -> None). None so far: every key of the shipped and the benchmark
# checkpoints is a field; any other key is an error naming it.
LEGACY_KEYS = {}


def training_env():
  """The task templates train on: pushed, a fifth of the episodes started in other motions."""
  return EnvConfig(push_dv=0.5, init_other_motions=0.2, init_noise=0.03)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
  """What a template is trained with: recorded in its checkpoint, and what `--resume`
  must match. Flat as a dict and on the command line (`env`'s fields included)."""

  motion: str = "trot"
  """Motion to imitate."""
  num_worlds: int = 256
  """Batched worlds."""
  steps_per_batch: int = 32
  """Control steps per world per iteration."""
  epochs: int = 4
  """PPO epochs per iteration."""
  minibatch: int = 2048
  """PPO minibatch size."""
  learning_rate: float = 3e-4
  """Adam learning rate (annealed linearly)."""
  gamma: float = 0.97
  """Discount."""
  lmbda: float = 0.95
  """GAE lambda."""
  clip_epsilon: float = 0.2
  """PPO clip."""
  entropy_coef: float = 0.0
  """Entropy bonus."""
  seed: int = 0
  """Seed."""
  env: EnvConfig = dataclasses.field(default_factory=training_env)
  """The training environment's task (flattened: its fields are flags and keys of their own)."""
  init_state_sources: tuple[str, ...] | None = None
  """Templates whose rollouts give --init_from_states starts (default: every other motion); a
  repeated motion gets more of them."""
  init_state_rows: int = 2048
  """--init_from_states: rows of rollout states per mention of a source template."""
  overlap: bool = False
  """Collect the next batch while the PPO update runs (policy one update behind; more samples
  per hour on few cores)."""
  hidden: tuple[int, ...] = (256, 256)
  """Hidden layer widths of the actor's and the critic's MLPs."""
  activation: Activation = "elu"
  """The nonlinearity between the hidden layers of the actor and the critic."""
  observation_size: int = dataclasses.field(default=observations.SIZE, metadata={"flag": None})
  """Size of the observation vector the networks take (recorded, not chosen)."""

  def __post_init__(self):
    networks.activation_class(self.activation)  # a clear error for an unknown one
    if not self.hidden or any(int(width) < 1 for width in self.hidden):
      raise ValueError(f"hidden must be one or more positive layer widths; got {self.hidden!r}")

  @classmethod
  def from_dict(cls, config, where="checkpoint"):
    """A `PPOConfig` from a checkpoint's `config` dict (see the module docstring)."""
    return settings.from_dict(cls, config, where=where, legacy=LEGACY_KEYS)

  def to_dict(self):
    """The flat dict a checkpoint stores (tuples as lists)."""
    return settings.to_dict(self)

  def replace(self, **changes):
    """A copy with `changes` (flat names: `replace(push_dv=0.0)` changes `env`)."""
    return settings.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """How one PPO run is carried out: its budget, where it collects, how often it saves.
  Not part of the checkpoint's config: a resumed run may change any of them."""

  total_frames: int = 20_000_000
  """Frames (samples) to train for."""
  max_hours: float = 0.75
  """Stop after this much wall-clock time."""
  checkpoint_every: int = 10
  """Iterations between checkpoints."""
  resume: bool = False
  """Continue from <run_dir>/checkpoint.pt."""
  threads: int | None = None
  """Physics threads (default: every core this process may use, `utils.available_cores`)."""
  update_threads: int | None = dataclasses.field(default=None, metadata={"flag": None})
  """Torch threads for the PPO update (default: --threads, or every core this process may use)."""
  backend: Backend = "local"
  """Collect in this process (local), in --collectors worker processes on this machine
  (multiprocess), or on a Ray cluster (ray)."""
  collection: Collection = "lean"
  """--backend=local: how batches are collected. lean: `sim.collection.LeanCollector`,
  the same batches as TorchRL's `Collector` seed for seed, without its per-step machinery;
  pipelined: the worlds in two halves, one half's physics stepping while the other's
  policy, rewards and observations run (another random stream); torchrl: TorchRL's
  `Collector` itself."""
  collectors: int = 2
  """--backend=multiprocess: worker processes (one per core)."""
  ray_address: str | None = dataclasses.field(default=None, metadata={"flag": "address"})
  """--backend=ray: the cluster's address (default: start one)."""
  ray_collectors: int = 2
  """--backend=ray: remote collector workers."""
  progress: bool = dataclasses.field(default=True, metadata={"flag": None})
  """Show a progress bar."""
  label: str | None = dataclasses.field(default=None, metadata={"flag": None})
  """The progress bar's stage, e.g. `imitation T+C+J: 2 of 8` (default: `train <name>`)."""
  init_state_templates_dir: str | None = None
  """--init_from_states: take each --init_state_sources template from this folder of
  <motion>.pt where it holds one (templates not shipped yet, your own), else the shipped one."""
  snapshots: tuple = dataclasses.field(default=(), metadata={"flag": None})
  """Sample counts at which the run also keeps a copy of its checkpoint,
  `<run_dir>/snapshot_<samples>.pt` (the first iteration at or past each): the points of a
  budget curve, read from one run whose learning rate anneals over the whole budget."""
