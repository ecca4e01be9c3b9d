"""The tasks' planners: they send motion requests and directives to a `UnifiedController`.

    from tmt_dmc.tasks import planners

    planner = planners.HoleJumpPlanner(controller, ComposerRunner(env))
    result = planners.run_episode(env, controller, planner)

`base`: the `Planner` interface and `run_episode`; `hole_jump` and `goal_reach`: each
task's planner; `jump_footprint`: where a run->jump switch puts the feet, measured in
simulation; `measurements`: a template's real turn rate and speed swing.
"""

from tmt_dmc.tasks.planners.base import Planner, run_episode
from tmt_dmc.tasks.planners.goal_reach import GoalReachPlanner
from tmt_dmc.tasks.planners.hole_jump import DEFAULT_PLANS, SPEED_LAG_S, HoleJumpPlanner, JumpPlan
from tmt_dmc.tasks.planners.jump_footprint import (
  JumpFootprint,
  flight_of,
  footprint_of,
  footprint_summary,
  measure_jump_footprint,
)
from tmt_dmc.tasks.planners.measurements import achieved_turn_rate, speed_profile_of

__all__ = [
  "DEFAULT_PLANS",
  "SPEED_LAG_S",
  "GoalReachPlanner",
  "HoleJumpPlanner",
  "JumpFootprint",
  "JumpPlan",
  "Planner",
  "achieved_turn_rate",
  "flight_of",
  "footprint_of",
  "footprint_summary",
  "measure_jump_footprint",
  "run_episode",
  "speed_profile_of",
]
