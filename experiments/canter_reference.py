"""A canter reference the walker's physics can produce: its body's forward speed, height and
pitch over the cycle fitted so that the stance feet can supply what the motion asks.

The built-in canter (`motions/library.py`) keeps the body's forward speed constant and
rocks it by hand; its inverse dynamics (`python -m tmt_dmc.motions.feasibility
--motions=canter`) leave 0.37 of the weight unsupplied in stance and ask the hips for
1.36 times their torque. In single support a foot behind or ahead of the centre of mass
can only push along the line to it, so the body must brake and speed up, and pitch, in
step with the beats. This program keeps the canter's footfalls (beats, duty, suspension)
and fits the body's profiles to them: piecewise-linear relative speed knots, Hermite knots
of height in stance with a ballistic suspension, and Hermite knots of pitch with a constant
pitch rate in the air, minimising the residual force and moment of
`dynamics.reference_dynamics` and the joint torques above 0.9 of their limits.

    python -m experiments.canter_reference --out=experiments/results/canter_reference

writes `<out>.json` (the fitted parameters, the summaries before and after) and prints the
summaries. The built-in canter is not changed: the fitted profiles are a candidate for it.
"""

import dataclasses
import json

import numpy as np
from absl import app, flags
from scipy import optimize

from tmt_dmc.motions import dynamics, gait, library

FLAGS = flags.FLAGS
flags.DEFINE_string("out", "experiments/results/canter_reference", "Output path, no suffix.")
flags.DEFINE_integer("samples", 60, "Phases of the cycle the fit's inverse dynamics samples.")
flags.DEFINE_integer("evaluations", 3000, "The optimiser's budget of objective evaluations.")
flags.DEFINE_float("speed_factor", 1.0, "The stride's speed as a factor of the canter's 1.8 m/s.")

SPEED_PHASES = np.arange(8) / 8.0
# Shifted phases, as the built-in writes them: beats at 0.9, 0.1 and 0.3, suspension
# from LIFTOFF to LANDING.
LIFTOFF = library.CANTER_LIFTOFF - 0.1
LANDING = 0.9
STANCE_HEIGHT_PHASES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
STANCE_PITCH_PHASES = (0.1, 0.3, 0.5)
TORQUE_MARGIN = 0.9


def unpack(x, base):
  """The `GaitParameters` of the parameter vector `x`, the built-in's footfalls kept."""
  x = np.asarray(x, dtype=np.float64)
  speeds = np.maximum(x[:8], 0.2)
  lift_height, land_height = x[8], x[9]
  stance_heights = x[10:16]
  stance_rates = x[16:22]
  pitch0, pitch_rate = x[22], x[23]
  stance_pitches, stance_pitch_rates = x[24:27], x[27:30]
  flight = gait.ballistic_knots(LIFTOFF, LANDING, base.period, lift_height, land_height)
  heights = list(flight) + [
    (p, h, r) for p, h, r in zip(STANCE_HEIGHT_PHASES, stance_heights, stance_rates, strict=True)
  ]
  suspension = (LANDING - LIFTOFF) * base.period
  pitches = [(LIFTOFF, pitch0, pitch_rate), (LANDING, pitch0 + pitch_rate * suspension, pitch_rate)]
  pitches += list(zip(STANCE_PITCH_PHASES, stance_pitches, stance_pitch_rates, strict=True))
  return dataclasses.replace(
    base,
    speed_knots=tuple(zip(SPEED_PHASES, speeds, strict=True)),
    height_knots=tuple(sorted(heights)),
    pitch_knots=tuple(sorted(pitches)),
  )


def initial_vector(base):
  """The built-in's profiles in this parameterisation: a constant speed, its heights and
  pitches read off its own splines."""
  built = gait.Gait(base)
  heights = built.root_position(np.array(STANCE_HEIGHT_PHASES))[:, 2]
  h = 1e-4
  rates = [
    (built.root_position(p + h)[2] - built.root_position(p - h)[2]) / (2 * h * base.period)
    for p in STANCE_HEIGHT_PHASES
  ]
  pitches = built.root_pitch(np.array(STANCE_PITCH_PHASES))
  pitch_rates = [
    (built.root_pitch(p + h) - built.root_pitch(p - h)) / (2 * h * base.period)
    for p in STANCE_PITCH_PHASES
  ]
  lift = built.root_position(LIFTOFF)[2]
  land = built.root_position(LANDING)[2]
  pitch0 = built.root_pitch(LIFTOFF)
  pitch_rate = (built.root_pitch(LANDING) - pitch0) / ((LANDING - LIFTOFF) * base.period)
  return np.concatenate(
    [np.ones(8), [lift, land], heights, rates, [pitch0, pitch_rate], pitches, pitch_rates]
  )


def measure(params, samples):
  """The reference dynamics of `params`, as the feasibility check computes them."""
  return dynamics.reference_dynamics(gait.Gait(params).motion(), samples=samples)


def cost(result):
  """Mean squared residual (force in weights, moment in weights at the lever) away from
  contact changes, plus the squared torque excess over `TORQUE_MARGIN` of the limits."""
  keep = ~result.at_contact_change
  force = result.residual_force[keep] / result.weight
  moment = result.residual_moment[keep] / (result.weight * dynamics.LEVER_M)
  excess = np.maximum(result.torque_ratio[keep] - TORQUE_MARGIN, 0.0)
  return float(np.mean(force**2) + np.mean(moment**2) + np.mean(np.sum(excess**2, axis=-1)))


def fit(base, samples, evaluations):
  """Powell's method from the built-in's profiles; returns (x0, x, cost0, cost)."""
  x0 = initial_vector(base)

  def objective(x):
    try:
      return cost(measure(unpack(x, base), samples))
    except ValueError:  # an unreachable foot or a bad knot: out of the feasible set
      return 1e3

  start = objective(x0)
  solution = optimize.minimize(
    objective, x0, method="Powell", options={"maxfev": evaluations, "xtol": 1e-3, "ftol": 1e-4}
  )
  return x0, solution.x, start, float(solution.fun)


def main(argv):
  del argv
  base = library.parameters("canter")
  base = dataclasses.replace(base, speed=base.speed * FLAGS.speed_factor)
  x0, x, start, end = fit(base, FLAGS.samples, FLAGS.evaluations)
  before = measure(unpack(x0, base), 200).summary()
  after = measure(unpack(x, base), 200).summary()
  fitted = unpack(x, base)
  record = {
    "speed": base.speed,
    "cost_before": start,
    "cost_after": end,
    "before": before,
    "after": after,
    "speed_knots": [list(k) for k in fitted.speed_knots],
    "height_knots": [list(k) for k in fitted.height_knots],
    "pitch_knots": [list(k) for k in fitted.pitch_knots],
    "vector": x.tolist(),
  }
  with open(f"{FLAGS.out}.json", "w") as handle:
    json.dump(record, handle, indent=1, default=float)
  for name, summary in (("before", before), ("after", after)):
    print(name, json.dumps({k: v for k, v in summary.items() if k != "infeasible_phases"}))


if __name__ == "__main__":
  app.run(main)
