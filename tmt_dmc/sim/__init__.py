"""The batched engine: N worlds of one compiled model, and its TorchRL environments."""

from tmt_dmc.sim.composer_wrapper import ComposerEnvWrapper
from tmt_dmc.sim.env import BatchedQuadrupedEnv, EnvConfig
from tmt_dmc.sim.physics import BatchedPhysics, ModelIndex, build_model

__all__ = [
  "BatchedPhysics",
  "BatchedQuadrupedEnv",
  "ComposerEnvWrapper",
  "EnvConfig",
  "ModelIndex",
  "build_model",
]
