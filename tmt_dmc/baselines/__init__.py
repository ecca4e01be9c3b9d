"""The paper's Table 1 strategies, each a controller with the `UnifiedController` interface.

- `motion_imitation`: one policy imitating a stitched clip of every motion (trained).
- `gating`: a gating network mixing the frozen templates' actions (trained).
- `value_function`: the templates, switching when the destination's value is high.
- `tmt`: the templates and the transition tensor.

Each controller has `templates`, `pending`, `rng`, `request(runner, worlds, motion,
directive=None)` and `act(runner)`, so one `tmt_dmc.tensor.success.evaluate_pairs`
measures them all; `python -m benchmarks.compare` trains, times and compares them.
"""

from tmt_dmc.baselines import gating, motion_imitation, tmt, value_function
from tmt_dmc.baselines.common import PolicyController, RequestEnv, check_vocabulary

STRATEGIES = (motion_imitation.STRATEGY, gating.STRATEGY, value_function.STRATEGY, tmt.STRATEGY)
TRAINED = (motion_imitation.STRATEGY, gating.STRATEGY)
USES_TEMPLATES = (gating.STRATEGY, value_function.STRATEGY, tmt.STRATEGY)

__all__ = [
  "STRATEGIES",
  "TRAINED",
  "USES_TEMPLATES",
  "PolicyController",
  "RequestEnv",
  "check_vocabulary",
  "gating",
  "motion_imitation",
  "tmt",
  "value_function",
]
