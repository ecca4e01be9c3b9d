"""The hole-jump planner's jump plans: how wide a hole each one clears, and from where.

    python -m benchmarks.jump_plans --json_out=benchmarks/results/tasks/jump_plans.json \
        --plot_out=benchmarks/results/tasks/jump_plans.png

Per plan of `planners.DEFAULT_PLANS` (the jump's speed directive, and which of its flights
after the switch crosses the hole) and per measured canter speed: the gap between the last
foot off and the first foot down, per canter phase at the switch
(`planners.measure_jump_footprint`, flat ground), and the widest hole the planner takes the
plan for (the gap less its take-off and landing clearances and the room it keeps on both
edges). The plot draws the gaps, the phases where the jump falls greyed out, against the
task's hole widths plus those allowances.
"""

import dataclasses

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import utils
from tmt_dmc.tasks import planners
from tmt_dmc.tasks.hole_jump import BODY_LENGTH, MAX_HOLE_WIDTH
from tmt_dmc.unified import make_controller

FLAGS = flags.FLAGS
flags.DEFINE_list("hole_widths", ["0.4", "0.645", "0.9675"], "Widths drawn on the plot, m.")
flags.DEFINE_string("json_out", None, "Where to write the figures.")
flags.DEFINE_string("plot_out", None, "Where to write the plot (PNG).")


class _NoRunner:
  """What the planner reads off a runner before an episode: nothing but its task."""

  task = None


def main(argv):
  del argv
  torch.set_num_threads(1)
  controller = make_controller()
  planner = planners.HoleJumpPlanner(controller, _NoRunner())
  rows = []
  for plan in planner.plans:
    footprints = planner.footprints(plan)  # measured as an episode's planner measures them
    rows.append(
      {
        **dataclasses.asdict(plan),
        "widest_clearable_hole_m": round(planner.widest_hole(plan), 3),
        "footprints": [planners.footprint_summary(f, planner.min_alive) for f in footprints],
      }
    )
  allowance = planner.takeoff_clearance_m + planner.landing_clearance_m + 2 * planner.min_room_m
  widths = [float(w) for w in FLAGS.hole_widths]
  result = {
    "body_length_m": BODY_LENGTH,
    "max_hole_width_m": MAX_HOLE_WIDTH,
    "allowance_m": round(allowance, 3),
    "takeoff_clearance_m": planner.takeoff_clearance_m,
    "landing_clearance_m": planner.landing_clearance_m,
    "min_room_m": planner.min_room_m,
    "min_alive": planner.min_alive,
    "plans": rows,
    "plan_per_hole": {str(w): dataclasses.asdict(planner.plan_for((0.0, w))) for w in widths},
  }
  for row in rows:
    print(
      f"jump {row['jump_speed']:.2f} m/s, flight {row['flight']}: widest hole "
      f"{row['widest_clearable_hole_m']:.3f} m; gaps "
      + ", ".join(
        f"{f['widest_gap_m']:.3f} m at {f['switch_speed']:.2f} m/s" for f in row["footprints"]
      )
    )
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)
  if FLAGS.plot_out:
    _plot(rows, widths, allowance, planner.min_alive, FLAGS.plot_out)


def _plot(rows, widths, allowance, min_alive, path):
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, axes = plt.subplots(1, len(rows), figsize=(5.5 * len(rows), 4), sharey=True, squeeze=False)
  for ax, row in zip(axes[0], rows, strict=True):
    for footprint in row["footprints"]:
      gap = np.array(footprint["gap_m"], dtype=float)
      alive = np.array(footprint["alive"], dtype=float)
      phase = np.arange(len(gap)) / len(gap)
      (line,) = ax.plot(phase, gap, ":", alpha=0.5)
      safe = np.where(np.nan_to_num(alive) >= min_alive, gap, np.nan)
      ax.plot(
        phase,
        safe,
        "o-",
        color=line.get_color(),
        label=f"canter {footprint['switch_speed']:.2f} m/s",
      )
    for width in widths:
      ax.axhline(width + allowance, color="k", lw=0.8, ls="--")
      ax.text(0.01, width + allowance + 0.01, f"{width:.3f} m hole + {allowance:.2f}", fontsize=7)
    ax.set_title(
      f"jump at {row['jump_speed']:g} m/s, flight {row['flight']}: "
      f"clears {row['widest_clearable_hole_m']:.2f} m"
    )
    ax.set_xlabel("canter phase at the switch")
    ax.set_ylim(0.0, 1.3)
    ax.grid(alpha=0.3)
  axes[0][0].set_ylabel("gap, last foot off to first foot down (m)")
  axes[0][0].legend(fontsize=7, loc="lower center")
  fig.suptitle(f"Jump plans: dotted where under {min_alive:.0%} of the switches stay up")
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


if __name__ == "__main__":
  app.run(main)
