"""Command line: what each motion's reference asks of the walker (`tmt_dmc.motions.dynamics`).

    python -m tmt_dmc.motions.feasibility --motions=trot,jump --json_out=out/dynamics.json \\
        --plot_out=out/dynamics

Prints, per motion, the torso force and moment the reference's stance feet cannot supply
and the joint torques it needs against their limits, then the same by the number of feet
down (single supports, flights, ...); writes them as JSON and a plot per
motion (`<motion>_dynamics.png`). Run it on a new reference before training a template.
"""

import json
import os

import matplotlib
import numpy as np
from absl import app, flags

from tmt_dmc import characters, motions

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list(
  "motions", list(motions.MOTIONS), "Motions to analyse: registered names or .npz clip paths."
)
flags.DEFINE_integer("samples", 200, "Phases per cycle.")
flags.DEFINE_string("json_out", None, "Where to write the figures.")
flags.DEFINE_string("plot_out", None, "Folder for one <motion>_dynamics.png per motion.")


def plot(result, path):
  """A motion's `ReferenceDynamics` against its phase: stance, residuals, torque ratios."""
  feet = characters.get(motions.get(result.motion).character).feet
  phase = result.phase
  figure, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
  for leg in range(len(feet)):
    down = result.stance[:, leg]
    axes[0].fill_between(phase, leg, leg + 0.8 * down, step="post", color="tab:brown")
  axes[0].set_yticks(np.arange(len(feet)) + 0.4, feet)
  axes[0].set_title(f"{result.motion}: the reference's feet on the ground")
  axes[1].plot(phase, result.residual_force / result.weight, color="tab:red")
  axes[1].set_ylabel("residual force / weight")
  axes[2].plot(phase, result.residual_moment, color="tab:purple")
  axes[2].set_ylabel("residual moment, N m")
  # One line per joint with its side left out of the name (front_hip, knee, ...).
  groups = {}
  for j, joint in enumerate(result.joint_names):
    group = joint.replace("_left", "").replace("_right", "").replace("left_", "")
    groups.setdefault(group.replace("right_", ""), []).append(j)
  for group, joints in groups.items():
    axes[3].plot(phase, result.torque_ratio[:, joints].max(axis=1), label=group)
  axes[3].axhline(1.0, color="black", linewidth=0.8)
  axes[3].set_ylabel("|torque| / limit")
  axes[3].set_xlabel("phase")
  axes[3].legend(ncol=2, fontsize=7)
  for axis in axes[1:]:
    axis.grid(alpha=0.3)
  figure.tight_layout()
  figure.savefig(path, dpi=90)
  plt.close(figure)


def main(argv):
  del argv
  from tmt_dmc.motions import dynamics

  FLAGS.motions = motions.names_from_flag(FLAGS.motions, "--motions")
  rows = []
  if FLAGS.plot_out:
    os.makedirs(FLAGS.plot_out, exist_ok=True)
  print(
    "motion   stance residual force/weight (mean, peak)  moment N m (mean, peak)  "
    "flight residual force/weight (mean)  peak |torque|/limit (joint)  infeasible"
  )
  # A stride-scaled motion is analysed at each of its tabulated strides as well.
  cases = []
  for name in FLAGS.motions:
    motion = motions.get(name)
    cases.append((name, motion, None))
    for cycle in getattr(motion, "cycles", ()):
      cases.append((f"{name}_{cycle.speed:.2f}", cycle, cycle.speed))
  for name, motion, speed in cases:
    result = dynamics.reference_dynamics(motion, samples=FLAGS.samples)
    summary = result.summary()
    summary["stride_speed"] = speed
    worst = max(summary["peak_torque_ratio"], key=summary["peak_torque_ratio"].get)
    force, moment = (
      summary["stance_residual_force_per_weight"],
      summary["stance_residual_moment_nm"],
    )
    flight = summary["flight_residual_force_per_weight"]
    print(
      f"{name:11s} {force['mean']:20.2f} {force['peak']:6.2f} "
      f"{moment['mean']:19.1f} {moment['peak']:6.1f} "
      f"{(flight['mean'] if flight else float('nan')):27.2f} "
      f"{summary['peak_torque_ratio'][worst]:22.2f} ({worst}) {summary['infeasible_fraction']:8.2f}"
    )
    rows.append(summary)
    for count, figures in summary["by_support"].items():
      moments = figures.get("residual_moment_by_axis_nm", {})
      print(
        f"    {count} feet down: {figures['fraction']:.2f} of the cycle, residual "
        f"{figures['residual_force_per_weight']:.2f} of the weight, moment "
        + " ".join(f"{axis} {value:.1f}" for axis, value in moments.items())
        + f" N m, peak |torque|/limit {figures['peak_torque_ratio']:.2f}"
      )
    if FLAGS.plot_out:
      plot(result, os.path.join(FLAGS.plot_out, f"{name}_dynamics.png"))
  if FLAGS.json_out:
    os.makedirs(os.path.dirname(os.path.abspath(FLAGS.json_out)), exist_ok=True)
    with open(FLAGS.json_out, "w") as f:
      json.dump({"samples": FLAGS.samples, "motions": rows}, f, indent=2)


if __name__ == "__main__":
  app.run(main)
