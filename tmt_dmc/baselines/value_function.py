"""Value Function baseline (after DeepMimic): switch when the destination's value says so.

No training and no tensor: `UnifiedOptions(selection="value")` evaluates the
destination template's V_n(s, omega) at every step of a pending request and switches
at the best omega once it reaches `value_threshold` (at once when None, as the shipped
`benchmarks/results/tensor*/evaluate_value.json` were measured), or after `max_wait_s`.
Cost: the templates' training (their checkpoints' samples and wall-clock hours).
"""

from tmt_dmc.baselines import common
from tmt_dmc.unified import UnifiedController, UnifiedOptions

STRATEGY = "value_function"


def controller(templates, vocabulary, value_threshold=None, max_wait_s=2.0, seed=0):
  """(controller, cost) for `vocabulary`; cost = {"hours", "samples", "breakdown"}."""
  vocabulary = common.check_vocabulary(vocabulary)
  chosen = {m: templates[m] for m in vocabulary}
  options = UnifiedOptions(
    selection="value", value_threshold=value_threshold, max_wait_s=max_wait_s, seed=seed
  )
  unified = UnifiedController(chosen, options=options)
  cost = common.templates_cost(templates, vocabulary)
  return unified, {**cost, "breakdown": {"templates_hours": cost["hours"]}}
