"""How a template holds its own cycle across its speed range, by the tensor's stable test.

    python -m experiments.steady_by_speed --motion=jump \
        --json_out=benchmarks/results/templates/jump_steady_by_speed.json
    python -m experiments.steady_by_speed --motion=jump --checkpoint=runs/jump/checkpoint.pt

Per speed directive (evenly over the motion's range): worlds start in the template's own
reference at a random phase (joint noise 0.02 rad) and run unpushed, unswitched. It
reports the fraction that is stable within `--settle_s` by the very test a transition
must pass (`tensor.transitions.first_stable_step`, with the thresholds
`transitions.steady_state` gives this template over its whole range), the fraction
alive, and the median worst RMS pose error per cycle against that threshold. A speed
where a template is not stable on its own is one that no switch into it can pass at.
"""

import json

import numpy as np
import torch
from absl import app, flags

from tmt_dmc import motions, templates, utils
from tmt_dmc.sim.env import directive_range
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import transitions

FLAGS = flags.FLAGS


def define_flags():
  flags.DEFINE_enum("motion", "jump", list(motions.MOTIONS), "The template's motion.")
  flags.DEFINE_string("checkpoint", None, "A checkpoint (default: the shipped template).")
  flags.DEFINE_integer("speeds", 5, "Speed directives, evenly over the motion's range.")
  flags.DEFINE_integer("worlds", 128, "Worlds per speed.")
  flags.DEFINE_float("seconds", 5.0, "Seconds per world.")
  flags.DEFINE_float("settle_s", 3.0, "Stable within this many seconds (the tensor's test).")
  flags.DEFINE_integer("seed", 0, "Seed.")
  flags.DEFINE_string("json_out", None, "Where to write the figures.")


def steady_by_speed(template, speeds, worlds=128, seconds=5.0, settle_s=3.0, seed=0):
  """Rows of (speed, stable_rate, alive_rate, worst pose error per cycle) per speed."""
  name = template.name
  steady = transitions.steady_state({name: template}, (name,), seed=seed)[name]
  rows = []
  for k, speed in enumerate(speeds):
    runner = SwitchingWorlds((name,), worlds, seed=seed + 1 + k)
    try:
      dt = runner.control_timestep
      runner.reset_to_reference(
        np.arange(worlds), 0, runner.rng.random(worlds), [speed, 0.0], noise=0.02
      )
      steps = round(seconds / dt)
      pose = np.full((steps, worlds), np.inf)
      contacts = np.zeros((steps, worlds, 4), dtype=bool)
      reference = np.zeros((steps, worlds, 4), dtype=bool)
      alive = np.ones(worlds, dtype=bool)
      for step in range(steps):
        result = runner.step(template.act(runner.observe()), measure="transition")
        alive &= ~(result["fell"] | result["diverged"])
        pose[step, alive] = result["pose_error"][alive]
        contacts[step] = result["contacts"]
        reference[step] = template.motion.foot_contacts(runner.phase)
      cycle = transitions.stable_window_steps(np.full(worlds, template.period), dt)
      first = transitions.first_stable_step(
        pose,
        contacts,
        reference,
        cycle,
        np.full(worlds, steady["pose_error"]),
        np.full(worlds, steady["contact_agreement"]),
      )
    finally:
      runner.close()
    window = int(cycle[0])
    late = pose[steps - 2 * window :]
    worst = late.reshape(2, window, worlds).max(axis=1)[:, alive]
    rows.append(
      {
        "speed_directive": float(speed),
        "stable_rate": float(np.mean((first >= 0) & (first * dt <= settle_s) & alive)),
        "alive_rate": float(alive.mean()),
        "worst_pose_error_per_cycle": float(np.median(worst)) if worst.size else None,
      }
    )
  return {"thresholds": steady, "by_speed": rows}


def main(argv):
  del argv
  torch.set_num_threads(1)
  template = templates.load(FLAGS.checkpoint or FLAGS.motion)
  if template.name != FLAGS.motion:
    raise app.UsageError(f"--checkpoint is a {template.name!r} template, not {FLAGS.motion!r}")
  low, high = directive_range(template.motion)
  if high[0] <= low[0]:
    raise app.UsageError(f"{FLAGS.motion} holds still: it has no speed range to sweep")
  speeds = np.linspace(low[0], high[0], FLAGS.speeds)
  result = {
    "motion": template.name,
    "checkpoint": FLAGS.checkpoint or "shipped",
    "metadata": template.metadata,
    **steady_by_speed(template, speeds, FLAGS.worlds, FLAGS.seconds, FLAGS.settle_s, FLAGS.seed),
    "code_version": utils.code_version(),
  }
  print(json.dumps(result, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  define_flags()
  app.run(main)
