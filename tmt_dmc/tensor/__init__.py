"""The Transition Motion Tensor: outcomes of switching templates, their quality, queries.

- `outcomes`: `TransitionTensor`, the raw T[m, φ, n, ω] = (η, Δt, e, α), R samples a cell.
- `quality`: the consolidated outcome Γ, stability ψ and quality Q = ψ · Γ (`quality`),
  with user `Preferences`; `quality_reference` is the slow loop version, for tests.
- `queries`: `best_transition`, `best_reachable`, `top_k`, the ablation's selections and
  `plan_route` (multi-hop).
- `storage`: one self-describing `.npz` per tensor (`save`, `load`, `merge`, `update`,
  `resume`; `select`, the sub-tensor of some motions).
- `growth`: `extend` a tensor by new motions (only their pairs simulated, the old samples
  kept bit for bit), `drop` a motion.
"""

from tmt_dmc.tensor.quality import (
  BETA,
  Preferences,
  QualityTables,
  consolidated_samples,
  neighbourhood_radius,
  quality,
  quality_reference,
)
from tmt_dmc.tensor.queries import (
  Transition,
  best_reachable,
  best_transition,
  edge_cost,
  plan_route,
  route_seconds,
  tables_of,
  top_k,
)
from tmt_dmc.tensor.storage import check_templates, load, merge, resume, save, update
from tmt_dmc.tensor.transition_tensor import TEMPLATE_HASHES, TransitionTensor

__all__ = [
  "BETA",
  "TEMPLATE_HASHES",
  "Preferences",
  "QualityTables",
  "Transition",
  "TransitionTensor",
  "best_reachable",
  "best_transition",
  "check_templates",
  "consolidated_samples",
  "edge_cost",
  "load",
  "merge",
  "neighbourhood_radius",
  "plan_route",
  "route_seconds",
  "quality",
  "quality_reference",
  "resume",
  "save",
  "tables_of",
  "top_k",
  "update",
]
