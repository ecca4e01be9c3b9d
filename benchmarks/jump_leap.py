"""How far the jump template leaps: the figure that bounds the hole-jump task.

    python -m benchmarks.jump_leap --json_out=benchmarks/results/templates/jump_leap.json
    python -m benchmarks.jump_leap --checkpoint=runs/jump/checkpoint.pt

Per speed directive (the jump's range): alive rate without pushes, mean forward speed and
the gap between the last foot off and the first foot down of each flight
(`templates.evaluation.leap_statistics`), beside the reference's own gap.
"""

import json

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import motions, templates, utils
from tmt_dmc.sim.env import directive_range
from tmt_dmc.templates import TemplateController, checkpoint
from tmt_dmc.templates.robustness import leap_statistics

FLAGS = flags.FLAGS


def define_flags():
  """Defined only when run as a program: the tests import `reference_gap`."""
  flags.DEFINE_string("checkpoint", None, "A jump checkpoint (default: the shipped template).")
  flags.DEFINE_integer("worlds", 64, "Worlds per speed.")
  flags.DEFINE_float("seconds", 5.0, "Seconds per world.")
  flags.DEFINE_integer("seed", 0, "Seed.")
  flags.DEFINE_string("json_out", None, "Where to write the figures.")


def reference_gap(motion):
  """The reference cycle's gap between the last foot off and the first foot down, m."""
  phases = np.linspace(0.0, 2.0, 2000, endpoint=False) % 1.0
  x = motion.root_position(phases)[:, 0]
  x[1000:] += motion.speed * motion.period
  feet = motion.foot_positions(phases)[..., 0] + x[:, None]
  down = motion.foot_contacts(phases)
  airborne = ~down.any(axis=-1)
  begin = int(np.flatnonzero(airborne & ~np.roll(airborne, 1))[0])
  offs = [feet[np.flatnonzero(down[:begin, f])[-1], f] for f in range(4)]
  ons = [feet[begin + np.flatnonzero(down[begin:, f])[0], f] for f in range(4)]
  return float(min(ons) - max(offs))


def main(argv):
  del argv
  torch.set_num_threads(1)
  if FLAGS.checkpoint:
    template = TemplateController(checkpoint.load(FLAGS.checkpoint))
  else:
    template = templates.load("jump")
  motion = motions.get(template.motion.name)
  low, high = directive_range(motion)
  speeds = np.linspace(low[0], high[0], 3)
  rows = leap_statistics(template, speeds, FLAGS.worlds, FLAGS.seconds, FLAGS.seed)
  result = {
    "motion": motion.name,
    "checkpoint": FLAGS.checkpoint or "shipped",
    "metadata": template.metadata,
    "reference_gap_m": reference_gap(motion),
    "by_speed": rows,
    "code_version": utils.code_version(),
  }
  print(json.dumps(result, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  define_flags()
  app.run(main)
