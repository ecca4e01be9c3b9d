"""A biped jog its joints can produce: the pelvis's pitch over the step, and the stance and
swing's shape, fitted so that no joint is asked for more than its limit.

The balances of `BipedGaitParameters` (`balance_pitch`, `balance_pitch_in_stance`,
`stance_braking`) bring the jog's knee within its limit, but the pelvis then rocks by 13-15
degrees a step and asks the waist and hip for 1.3-1.7 times theirs
(`experiments.biped_jog_balance`). This program fits the pelvis's pitch as a few harmonics
of the step (started from the whole-cycle balance's own) together with the stance and
swing parameters, with `stance_braking` and `balance_com`, minimising the joint torques
above 0.9 of their limits and the force and moment the feet cannot supply, by Powell's
method on `dynamics.reference_dynamics`.

    python -m experiments.biped_jog_reference --json_out=experiments/results/biped_jog_reference.json

writes the start's and the fit's parameters and summaries. The built-in jog is not changed.
"""

import dataclasses

import numpy as np
from absl import app, flags
from scipy import optimize

from tmt_dmc import progress, utils
from tmt_dmc.motions import biped_gait, dynamics

FLAGS = flags.FLAGS
flags.DEFINE_integer("samples", 60, "Phases of the cycle the fit's inverse dynamics samples.")
flags.DEFINE_integer("evaluations", 1500, "The optimiser's budget of objective evaluations.")
flags.DEFINE_integer("harmonics", 8, "Harmonics of the step in the pelvis's pitch.")
flags.DEFINE_string("json_out", None, "Where to write the start, the fit and their summaries.")

TORQUE_MARGIN = 0.9
# The jog of the last row of experiments.biped_jog_balance, its pitch balance left out.
START = {
  "period": 0.7,
  "pelvis_height": 0.84,
  "toe_off_rate": 2.0,
  "foothold_offset": 0.0,
  "flat_end": 0.65,
  "stance_braking": True,
}
# The pelvis's mean forward lean, bounded: a jogger leans forward a little, never back.
MEAN_PITCH = (0.0, 0.15)
# The stance and swing parameters fitted beside the pitch, with their bounds.
SHAPE = {
  "pelvis_height": (0.8, 0.88),
  "foothold_offset": (-0.1, 0.06),
  "flat_end": (0.4, 0.8),
  "swing_lag": (0.6, 1.6),
  "swing_height": (0.08, 0.22),
  "swing_peak": (0.3, 0.6),
}


class PitchedJog(biped_gait.BipedGait):
  """A `BipedGait` whose pelvis pitch adds harmonics of the step: coefficients (cos, sin) of
  2, 4, 6, ... cycles per cycle (the two steps alike)."""

  def __init__(self, params, pitch_coefficients, balance_samples=150):
    self._coefficients = np.asarray(pitch_coefficients, dtype=np.float64).reshape(-1, 2)
    super().__init__(params, balance_samples=balance_samples)

  def pelvis_pitch(self, phase):
    pitch = super().pelvis_pitch(phase)
    for k, (cosine, sine) in enumerate(self._coefficients, start=1):
      angle = 4.0 * np.pi * k * np.asarray(phase, dtype=np.float64)
      pitch = pitch + cosine * np.cos(angle) + sine * np.sin(angle)
    return pitch


def balanced_pitch_coefficients(params, harmonics):
  """The step harmonics of the whole-cycle pitch balance's correction on `params`."""
  balanced = dataclasses.replace(params, balance_pitch=True, balance_pitch_in_stance=True)
  cycle = biped_gait.BipedGait(balanced, balance_samples=150)
  phase = np.arange(240) / 240
  correction = cycle.pelvis_pitch(phase) - params.pelvis_pitch
  out = []
  for k in range(1, harmonics + 1):
    angle = 4.0 * np.pi * k * phase
    out += [2.0 * np.mean(correction * np.cos(angle)), 2.0 * np.mean(correction * np.sin(angle))]
  return np.array(out), float(np.mean(correction))


def unpack(x, base, harmonics):
  """(params, pitch coefficients) of the vector x: the pitch's mean, its coefficients, then
  the `SHAPE` parameters."""
  shape = dict(zip(SHAPE, x[1 + 2 * harmonics :], strict=True))
  shape = {name: float(np.clip(value, *SHAPE[name])) for name, value in shape.items()}
  params = dataclasses.replace(base, pelvis_pitch=float(np.clip(x[0], *MEAN_PITCH)), **shape)
  return params, x[1 : 1 + 2 * harmonics]


def cost(result):
  """Ten times the mean squared torque excess over `TORQUE_MARGIN` of the limits, and the
  mean squared force (in weights) and moment (in weights at the lever) no foot supplies,
  contact changes left out (as `experiments.canter_reference` weighs them)."""
  keep = ~result.at_contact_change
  force = result.residual_force[keep] / result.weight
  moment = result.residual_moment[keep] / (result.weight * dynamics.LEVER_M)
  excess = np.maximum(result.torque_ratio[keep] - TORQUE_MARGIN, 0.0)
  return float(np.mean(force**2) + np.mean(moment**2) + 10.0 * np.mean(np.sum(excess**2, axis=-1)))


def summary(params, coefficients, samples=200):
  """The feasibility figures of one candidate, on the feasibility check's 200 phases."""
  cycle = PitchedJog(params, coefficients, balance_samples=600)
  result = dynamics.reference_dynamics(cycle.motion(), samples=samples).summary()
  pitch = np.degrees(cycle.pelvis_pitch(np.arange(samples) / samples))
  return {
    "stance_residual_per_weight": round(result["stance_residual_force_per_weight"]["mean"], 3),
    "flight_moment_nm": {
      k: round(v, 1) for k, v in result["flight_residual_moment_by_axis_nm"].items()
    },
    "pelvis_pitch_deg": [round(float(pitch.min()), 1), round(float(pitch.max()), 1)],
    "peak_torque_ratio": {k: round(v, 2) for k, v in result["peak_torque_ratio"].items()},
  }


def main(argv):
  del argv
  base = dataclasses.replace(biped_gait.parameters("biped_jog"), **START)
  harmonics = FLAGS.harmonics
  coefficients, mean = balanced_pitch_coefficients(base, harmonics)
  x0 = np.concatenate([[base.pelvis_pitch + mean], coefficients, [getattr(base, n) for n in SHAPE]])
  meter = progress.bar(total=FLAGS.evaluations, label="biped_jog fit", counts="evaluations")
  best = [np.inf]

  def objective(x):
    meter.update(1)
    try:
      params, pitch = unpack(x, base, harmonics)
      cycle = PitchedJog(params, pitch)
      value = cost(dynamics.reference_dynamics(cycle.motion(120), samples=FLAGS.samples))
    except ValueError:  # an unreachable foot: out of the feasible set
      return 1e3
    best[0] = min(best[0], value)
    meter.set_postfix(best=f"{best[0]:.4f}")
    return value

  start = objective(x0)
  solution = optimize.minimize(
    objective,
    x0,
    method="Powell",
    options={"maxfev": FLAGS.evaluations, "xtol": 1e-3, "ftol": 1e-4},
  )
  meter.close()
  rows = {}
  for name, x, value in (("start", x0, start), ("fit", solution.x, float(solution.fun))):
    params, pitch = unpack(x, base, harmonics)
    rows[name] = {
      "cost": value,
      "parameters": {n: getattr(params, n) for n in ("pelvis_pitch", *SHAPE)},
      "pitch_coefficients": [round(float(c), 5) for c in pitch],
      **summary(params, pitch),
    }
    print(name, rows[name])
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, {"harmonics": harmonics, "samples": FLAGS.samples, **rows})


if __name__ == "__main__":
  app.run(main)
