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
import json

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import utils
from tmt_dmc.tasks import planners
from tmt_dmc.tasks.hole_jump import BODY_LENGTH, MAX_HOLE_WIDTH
from tmt_dmc.tasks.planners import jump_footprint
from tmt_dmc.unified import make_controller

FLAGS = flags.FLAGS
flags.DEFINE_list("hole_widths", ["0.4", "0.645", "0.9675"], "Widths drawn on the plot, m.")
flags.DEFINE_string("json_out", None, "Where to write the figures.")
flags.DEFINE_string("plot_out", None, "Where to write the plot (PNG).")
flags.DEFINE_string(
  "replot", None, "Only redraw --plot_out from this written --json_out (no simulation, seconds)."
)
flags.DEFINE_string("cache_dir", jump_footprint.DEFAULT_CACHE_DIR, jump_footprint.CACHE_DIR_HELP)


class _NoRunner:
  """What the planner reads off a runner before an episode: nothing but its task."""

  task = None


def replot(json_path, path):
  """Redraws the plot at `path` from a written `--json_out` file."""
  with open(json_path) as file:
    result = json.load(file)
  widths = [float(w) for w in result["plan_per_hole"]]
  _plot(result["plans"], widths, result["allowance_m"], result["min_alive"], path)


def main(argv):
  del argv
  if FLAGS.replot:
    if not FLAGS.plot_out:
      raise app.UsageError("--replot redraws --plot_out: give --plot_out=PATH.png")
    replot(FLAGS.replot, FLAGS.plot_out)
    print(f"wrote {FLAGS.plot_out}")
    return
  torch.set_num_threads(1)
  jump_footprint.use_cache_dir(FLAGS.cache_dir or None)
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
  from matplotlib.lines import Line2D

  fig, axes = plt.subplots(
    1, len(rows), figsize=(5.5 * len(rows) + 1.4, 4.4), sharey=True, squeeze=False
  )
  colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
  speeds = []
  for ax, row in zip(axes[0], rows, strict=True):
    for k, footprint in enumerate(row["footprints"]):
      gap = np.array(footprint["gap_m"], dtype=float)
      alive = np.array(footprint["alive"], dtype=float)
      phase = np.arange(len(gap)) / len(gap)
      color = colors[k % len(colors)]
      ax.plot(phase, gap, ":", alpha=0.5, color=color)
      safe = np.where(np.nan_to_num(alive) >= min_alive, gap, np.nan)
      ax.plot(phase, safe, "o-", color=color, markersize=4)
      if k == len(speeds):
        speeds.append(footprint["run_speed"])
    for width in widths:
      ax.axhline(width + allowance, color="k", lw=0.8, ls="--")
    ax.set_title(
      f"jump at {row['jump_speed']:g} m/s, flight {row['flight']}: "
      f"clears {row['widest_clearable_hole_m']:.2f} m",
      fontsize=10,
    )
    ax.set_xlabel("canter phase at the switch")
    ax.set_ylim(0.0, 1.3)
    ax.grid(alpha=0.3)
  # The dashed lines' labels once, right of the last panel, where no data runs.
  last = axes[0][-1]
  for width in widths:
    last.annotate(
      f"{width:.3f} m hole\n+ {allowance:.2f} m allowance",
      (1.0, width + allowance),
      xycoords=("axes fraction", "data"),
      xytext=(4, 0),
      textcoords="offset points",
      va="center",
      fontsize=7,
    )
  axes[0][0].set_ylabel("gap, last foot off to first foot down (m)")
  handles = [
    Line2D([], [], color=colors[k % len(colors)], marker="o", markersize=4)
    for k in range(len(speeds))
  ]
  labels = [f"canter directive {speed:.2f} m/s" for speed in speeds]
  handles.append(Line2D([], [], color="grey", ls=":"))
  labels.append(f"phases where under {min_alive:.0%} of the switches stay up")
  handles.append(Line2D([], [], color="k", ls="--", lw=0.8))
  labels.append("gap a hole needs (its width + the planner's allowance)")
  fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
  fig.suptitle("Jump plans: the gap each canter phase gives, per plan", fontsize=11)
  fig.tight_layout(rect=(0, 0.11, 0.93, 1))
  fig.savefig(path, dpi=110)
  plt.close(fig)


if __name__ == "__main__":
  app.run(main)
