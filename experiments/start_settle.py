r"""Does the hole-jump planner's first switch need the start motion settled?

    python -m experiments.start_settle --start_settle_s=0 --task=hole_jump \
        --episodes=100 --seed=1000 --hole_width=0.1 --json_out=settle0.json

`python -m tmt_dmc.tasks.evaluate` with `HoleJumpPlanner(start_settle_s=...)` (its default
1 s) set from `--start_settle_s`: every other flag is tasks.evaluate's.
"""

from absl import app, flags

from tmt_dmc.tasks import evaluate
from tmt_dmc.tasks.planners import hole_jump

flags.DEFINE_float("start_settle_s", 1.0, "Seconds on the start motion before the first switch.")
FLAGS = flags.FLAGS


def main(argv):
  original = hole_jump.HoleJumpPlanner.__init__

  def settled(self, *args, **kwargs):
    kwargs.setdefault("start_settle_s", FLAGS.start_settle_s)
    original(self, *args, **kwargs)

  hole_jump.HoleJumpPlanner.__init__ = settled
  evaluate.main(argv)


if __name__ == "__main__":
  app.run(main)
