"""Value Function baseline (after DeepMimic): the destination's value decides when and where.

No training and no tensor: `UnifiedOptions(selection="value")` evaluates the
destination template's V_n(s, omega) at every step of a pending request. Once a whole
source cycle has been watched, it switches at the best omega at the first step whose best
value is at least `value_ratio` of its maximum over the last source cycle (and at least
`value_threshold` where given), or after `max_wait_s`, the same longest wait as TMT's.
`value_ratio` defaults to `unified.VALUE_RATIO`, chosen on seed 0; `value_ratio=0`
switches at once, at the best omega of the request's step (as the figures measured before
the option were).
Cost: the templates' training (their checkpoints' samples and wall-clock hours).
"""

from tmt_dmc.baselines import common
from tmt_dmc.unified import VALUE_RATIO, UnifiedController, UnifiedOptions

STRATEGY = "value_function"


def controller(
  templates, vocabulary, value_threshold=None, value_ratio=VALUE_RATIO, max_wait_s=2.0, seed=0
):
  """(controller, cost) for `vocabulary`; cost = {"hours", "samples", "breakdown"}."""
  vocabulary = common.check_vocabulary(vocabulary)
  chosen = {m: templates[m] for m in vocabulary}
  options = UnifiedOptions(
    selection="value",
    value_threshold=value_threshold,
    value_ratio=value_ratio,
    max_wait_s=max_wait_s,
    seed=seed,
  )
  unified = UnifiedController(chosen, options=options)
  cost = common.templates_cost(templates, vocabulary)
  return unified, {**cost, "breakdown": {"templates_hours": cost["hours"]}}
