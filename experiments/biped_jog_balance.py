"""What the biped's jog asks of its joints with the pitch balance in the flight only, through
the stance too, and with a braking stance: one row of inverse dynamics per variant.

The built-in jog (`tmt_dmc/motions/biped_gait.py`) asks its stance knee for 1.7 times its
220 N m. Its legs' swing changes the body's angular momentum about the pitch axis through
the stance, and a moment about the centre of mass can only come from the stance foot
pushing off the line to it, which puts the force far behind the knee. The rows turn the
balances on one by one (`BipedGaitParameters.balance_pitch`, `balance_pitch_in_stance`,
`stance_braking`), then move the flat foot under the centre of mass and lift the heel later,
then vary the swing's timing and lift on that last variant.

    python -m experiments.biped_jog_balance --json_out=experiments/results/biped_jog_balance.json

prints each row's stance residual force, flight moment, the pelvis's pitch range and the
peak torques over their limits (contact changes left out, as `motions.feasibility` does).
"""

import dataclasses

import numpy as np
from absl import app, flags

from tmt_dmc import progress, utils
from tmt_dmc.motions import biped_gait, dynamics

FLAGS = flags.FLAGS
flags.DEFINE_integer("samples", 200, "Phases of the cycle the inverse dynamics samples.")
flags.DEFINE_string("json_out", None, "Where to write the rows.")

# The jog lowered 2 cm with its toe roll ending on the move (docs/biped.md), 0.7 s a cycle.
BASE = {"period": 0.7, "pelvis_height": 0.86, "toe_off_rate": 2.0}
FOOT_UNDER_BODY = {"foothold_offset": 0.0, "flat_end": 0.65, "pelvis_height": 0.84}
VARIANTS = (
  ("no pitch balance", {}),
  ("balance_pitch (flight)", {"balance_pitch": True}),
  ("and balance_pitch_in_stance", {"balance_pitch": True, "balance_pitch_in_stance": True}),
  (
    "and stance_braking",
    {"balance_pitch": True, "balance_pitch_in_stance": True, "stance_braking": True},
  ),
  (
    "and the flat foot under the body, heel up at 0.65",
    {
      "balance_pitch": True,
      "balance_pitch_in_stance": True,
      "stance_braking": True,
      **FOOT_UNDER_BODY,
    },
  ),
)


# The swing's timing and lift, on the last variant.
SWING_GRID = tuple(
  (
    f"last, swing_lag={lag}, swing_height={height}",
    {**VARIANTS[-1][1], "swing_lag": lag, "swing_height": height},
  )
  for lag in (0.8, 1.0, 1.3)
  for height in (0.12, 0.2)
)


def row(label, changes, samples):
  """One variant's figures."""
  changes = {**BASE, **changes}
  params = dataclasses.replace(biped_gait.parameters("biped_jog"), **changes)
  cycle = biped_gait.BipedGait(params)
  summary = dynamics.reference_dynamics(cycle.motion(), samples=samples).summary()
  pitch = np.degrees(cycle.pelvis_pitch(np.arange(samples) / samples))
  peaks = summary["peak_torque_ratio"]
  return {
    "variant": label,
    "changes": changes,
    "stance_residual_per_weight": round(summary["stance_residual_force_per_weight"]["mean"], 3),
    "flight_moment_nm": {
      axis: round(value, 1) for axis, value in summary["flight_residual_moment_by_axis_nm"].items()
    },
    "pelvis_pitch_deg": [round(float(pitch.min()), 1), round(float(pitch.max()), 1)],
    "peak_torque_ratio": {joint: round(value, 2) for joint, value in peaks.items()},
  }


def main(argv):
  del argv
  rows = []
  for label, changes in progress.bar(VARIANTS + SWING_GRID, "biped_jog", "variants"):
    rows.append(row(label, changes, FLAGS.samples))
    top = sorted(rows[-1]["peak_torque_ratio"].items(), key=lambda item: -item[1])[:4]
    print(
      f"{label}: stance residual {rows[-1]['stance_residual_per_weight']}, flight moment "
      f"{rows[-1]['flight_moment_nm']}, pelvis pitch {rows[-1]['pelvis_pitch_deg']} deg, "
      f"peaks {dict(top)}"
    )
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, {"samples": FLAGS.samples, "rows": rows})


if __name__ == "__main__":
  app.run(main)
