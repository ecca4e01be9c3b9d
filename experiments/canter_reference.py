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
pitch rate in the air, and the front and the hind feet's footholds (ahead of or behind the
point below the hip), minimising the residual force and moment of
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

from tmt_dmc import characters
from tmt_dmc.motions import dynamics, gait, library

FLAGS = flags.FLAGS
flags.DEFINE_string("out", "experiments/results/canter_reference", "Output path, no suffix.")
flags.DEFINE_integer("samples", 100, "Phases of the cycle the fit's inverse dynamics samples.")
flags.DEFINE_integer("evaluations", 3000, "The optimiser's budget of objective evaluations.")
flags.DEFINE_float("speed_factor", 1.0, "The stride's speed as a factor of the canter's 1.8 m/s.")
flags.DEFINE_float(
  "duty", None, "Each foot's share of the cycle on the ground (default the canter's 0.32)."
)
flags.DEFINE_bool(
  "balance_com",
  False,
  "Move the torso against the legs so that the whole body's centre of mass follows the "
  "planned path (`GaitParameters.balance_com`): the suspension's arc is the centre of mass's.",
)

flags.DEFINE_bool(
  "balance_pitch",
  False,
  "Turn the torso against the legs so that the whole body's angular momentum stays constant "
  "through the suspension (`GaitParameters.balance_pitch`).",
)
flags.DEFINE_float(
  "foot_inward",
  None,
  "Start the footholds this far (m) towards the midline and fit their widths (front and "
  "hind pair) too; unset keeps the built-in's widths, unfitted. A single support's foot "
  "off the midline asks for a roll moment it cannot give.",
)

SPEED_PHASES = np.arange(8) / 8.0
# Shifted phases, as the built-in writes them: beats at 0.9, 0.1 and 0.3, the suspension
# from the leading foreleg's lift-off (0.3 + duty) to LANDING.
LANDING = 0.9
STANCE_HEIGHT_PHASES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
STANCE_PITCH_PHASES = (0.1, 0.3, 0.5)
TORQUE_MARGIN = 0.9
HEIGHT_BAND = 0.03


def liftoff_phase(base):
  """The leading foreleg's lift-off: the suspension's start."""
  return base.touchdown_phases[0] + base.duty[0]


def unpack(x, base):
  """The `GaitParameters` of the parameter vector `x`, the built-in's footfalls kept."""
  x = np.asarray(x, dtype=np.float64)
  speeds = np.maximum(x[:8], 0.2)
  lift_height, land_height = x[8], x[9]
  stance_heights = x[10:16]
  stance_rates = x[16:22]
  pitch0, pitch_rate = x[22], x[23]
  stance_pitches, stance_pitch_rates = x[24:27], x[27:30]
  front_dx, hind_dx = x[30], x[31]
  offsets = {
    leg: ((front_dx if leg.startswith("front") else hind_dx), dy)
    for leg, (_, dy) in zip(characters.get(base.character).feet, base.foot_offsets, strict=True)
  }
  if len(x) > 32:  # the footholds' widths fitted too: inward of the leg's plane, per pair
    offsets = {
      leg: (dx, inward_dy(leg, x[32] if leg.startswith("front") else x[33]))
      for leg, (dx, _) in offsets.items()
    }
  liftoff = liftoff_phase(base)
  flight = gait.ballistic_knots(liftoff, LANDING, base.period, lift_height, land_height)
  heights = list(flight) + [
    (p, h, r) for p, h, r in zip(STANCE_HEIGHT_PHASES, stance_heights, stance_rates, strict=True)
  ]
  suspension = (LANDING - liftoff) * base.period
  pitches = [(liftoff, pitch0, pitch_rate), (LANDING, pitch0 + pitch_rate * suspension, pitch_rate)]
  pitches += list(zip(STANCE_PITCH_PHASES, stance_pitches, stance_pitch_rates, strict=True))
  return dataclasses.replace(
    base,
    speed_knots=tuple(zip(SPEED_PHASES, speeds, strict=True)),
    height_knots=tuple(sorted(heights)),
    pitch_knots=tuple(sorted(pitches)),
    foot_offsets=offsets,
  )


def inward_dy(leg, inward):
  """A foothold's `foot_offsets` dy that sets it `inward` (m) towards the body's midline."""
  return -inward if leg.endswith("left") else inward


def initial_vector(base, inward=None):
  """The built-in's profiles in this parameterisation: a constant speed, its heights and
  pitches read off its own splines."""
  built = gait.Gait(dataclasses.replace(base, balance_com=False, balance_pitch=False))  # planned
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
  liftoff = liftoff_phase(base)
  lift = built.root_position(liftoff)[2]
  land = built.root_position(LANDING)[2]
  pitch0 = built.root_pitch(liftoff)
  pitch_rate = (built.root_pitch(LANDING) - pitch0) / ((LANDING - liftoff) * base.period)
  return np.concatenate(
    [
      np.ones(8),
      [lift, land],
      heights,
      rates,
      [pitch0, pitch_rate],
      pitches,
      pitch_rates,
      [base.foot_offsets[0][0], base.foot_offsets[2][0]],
      [] if inward is None else [inward, inward],
    ]
  )


def measure(params, samples, balance_samples=600):
  """The reference dynamics of `params`, as the feasibility check computes them (the fit's
  search fits `balance_com`'s correction on fewer phases)."""
  cycle = gait.Gait(params, balance_samples=balance_samples)
  return dynamics.reference_dynamics(cycle.motion(), samples=samples)


def cost(result, params):
  """Mean squared residual (force in weights, moment in weights at the lever) away from
  contact changes, half the squared peak of each (so that no phase is given up for the
  mean), ten times the squared torque excess over `TORQUE_MARGIN` of the limits, and the
  squared root height beyond `HEIGHT_BAND` of the built-in's 0.30 m (a deep crouch
  buys support with knee torque)."""
  keep = ~result.at_contact_change
  force = result.residual_force[keep] / result.weight
  moment = result.residual_moment[keep] / (result.weight * dynamics.LEVER_M)
  excess = np.maximum(result.torque_ratio[keep] - TORQUE_MARGIN, 0.0)
  planned = gait.Gait(dataclasses.replace(params, balance_com=False, balance_pitch=False))
  heights = planned.root_position(np.linspace(0.0, 1.0, 100, endpoint=False))[:, 2]
  band = np.maximum(np.abs(heights - 0.30) - HEIGHT_BAND, 0.0)
  return float(
    np.mean(force**2)
    + np.mean(moment**2)
    + 0.5 * (force.max() ** 2 + moment.max() ** 2)
    + 10.0 * np.mean(np.sum(excess**2, axis=-1))
    + 100.0 * np.mean(band**2)
  )


def fit(base, samples, evaluations, inward=None):
  """Powell's method from the built-in's profiles (and, with `inward`, footholds that far
  towards the midline, their widths fitted too); returns (x0, x, cost0, cost)."""
  x0 = initial_vector(base, inward)

  def objective(x):
    try:
      params = unpack(x, base)
      return cost(measure(params, samples, balance_samples=150), params)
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
  if FLAGS.duty is not None:
    base = dataclasses.replace(base, duty=FLAGS.duty)
  base = dataclasses.replace(base, balance_com=FLAGS.balance_com, balance_pitch=FLAGS.balance_pitch)
  x0, x, start, end = fit(base, FLAGS.samples, FLAGS.evaluations, FLAGS.foot_inward)
  before = measure(unpack(x0, base), 200).summary()
  after = measure(unpack(x, base), 200).summary()
  fitted = unpack(x, base)
  record = {
    "speed": base.speed,
    "duty": base.duty[0],
    "balance_com": base.balance_com,
    "balance_pitch": base.balance_pitch,
    "foot_inward": FLAGS.foot_inward,
    "cost_before": start,
    "cost_after": end,
    "before": before,
    "after": after,
    "speed_knots": [list(k) for k in fitted.speed_knots],
    "height_knots": [list(k) for k in fitted.height_knots],
    "pitch_knots": [list(k) for k in fitted.pitch_knots],
    "foot_offsets": [list(k) for k in fitted.foot_offsets],
    "vector": x.tolist(),
  }
  with open(f"{FLAGS.out}.json", "w") as handle:
    json.dump(record, handle, indent=1, default=float)
  for name, summary in (("before", before), ("after", after)):
    print(name, json.dumps({k: v for k, v in summary.items() if k != "infeasible_phases"}))


if __name__ == "__main__":
  app.run(main)
