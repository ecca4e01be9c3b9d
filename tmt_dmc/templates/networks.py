"""Policy and value networks of a template controller, as TorchRL modules.

pi(a | s, phi, c) is a `ProbabilisticActor` with a `TanhNormal` over [-1, 1]^12 and a
state-independent scale; V(s, phi) is a `ValueOperator`. The phase phi and the
directive c are part of the observation vector (see `tmt_dmc.sim.observations`). Both
networks share one running observation normalizer, whose statistics travel in the
checkpoint with the weights.
"""

import torch
from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator


class ObservationNormalizer(nn.Module):
  """Running mean and variance of observations (Chan et al.'s parallel update)."""

  def __init__(self, size, clip=10.0, epsilon=1e-4):
    super().__init__()
    self.clip = clip
    self.register_buffer("count", torch.tensor(epsilon, dtype=torch.float64))
    self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
    self.register_buffer("var", torch.ones(size, dtype=torch.float64))

  @torch.no_grad()
  def update(self, batch):
    batch = batch.reshape(-1, batch.shape[-1]).to(torch.float64)
    count = batch.shape[0]
    mean, var = batch.mean(0), batch.var(0, unbiased=False)
    delta = mean - self.mean
    total = self.count + count
    self.mean += delta * count / total
    self.var.copy_(
      (self.var * self.count + var * count + delta**2 * self.count * count / total) / total
    )
    self.count.copy_(total)

  def forward(self, observation):
    std = torch.sqrt(self.var).clamp_min(1e-3).to(observation.dtype)
    normalized = (observation - self.mean.to(observation.dtype)) / std
    return normalized.clamp(-self.clip, self.clip)


class Normalized(nn.Module):
  """`body` applied to the observations as `normalizer` scales them."""

  def __init__(self, normalizer, body):
    super().__init__()
    self.normalizer = normalizer
    self.body = body

  def forward(self, observation):
    return self.body(self.normalizer(observation))


# The hidden layers' nonlinearities a template may be built with (`PPOConfig.activation`).
ACTIVATIONS = {"elu": nn.ELU, "tanh": nn.Tanh, "relu": nn.ReLU}


def activation_class(name):
  """The `torch.nn` module class of an activation named in `ACTIVATIONS`."""
  if name not in ACTIVATIONS:
    raise ValueError(f"unknown activation {name!r}; expected one of {sorted(ACTIVATIONS)}")
  return ACTIVATIONS[name]


def make_networks(
  observation_size, action_size, hidden=(256, 256), initial_log_std=-1.0, activation="elu"
):
  """(actor, critic, normalizer) for one template controller: MLPs of `hidden` widths with
  the named `activation` between their layers."""
  normalizer = ObservationNormalizer(observation_size)
  policy_body = MLP(
    in_features=observation_size,
    out_features=action_size,
    num_cells=list(hidden),
    activation_class=activation_class(activation),
  )
  # Small last layer: the policy starts as the reference motion plus a little noise.
  with torch.no_grad():
    policy_body[-1].weight.mul_(0.01)
    policy_body[-1].bias.zero_()
  policy = nn.Sequential(
    Normalized(normalizer, policy_body),
    AddStateIndependentNormalScale(action_size, scale_lb=1e-3, init_value=initial_log_std),
  )
  actor = ProbabilisticActor(
    TensorDictModule(policy, in_keys=["observation"], out_keys=["loc", "scale"]),
    in_keys=["loc", "scale"],
    distribution_class=TanhNormal,
    distribution_kwargs={"low": -1.0, "high": 1.0},
    return_log_prob=True,
  )
  value_body = MLP(
    in_features=observation_size,
    out_features=1,
    num_cells=list(hidden),
    activation_class=activation_class(activation),
  )
  critic = ValueOperator(Normalized(normalizer, value_body), in_keys=["observation"])
  return actor, critic, normalizer
