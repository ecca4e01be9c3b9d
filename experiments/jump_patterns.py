"""Which footfall pattern can leap the hole task's gap within the dog's torque limits?

    python -m experiments.jump_patterns --json_out=experiments/results/jump_patterns.json

The hole-jump task's hole is one body length, 0.645 m, and lies between the last foothold
before a flight and the first after it (foot centres, as `planners.jump_footprint`
measures a template's). Two patterns, each over a grid, each reference balanced
(`GaitParameters.balance_com`, `balance_pitch`: nothing asked of the air) and judged by
the inverse-dynamics check (`tmt_dmc.motions.dynamics`) at 240 phases:

- **bounce**: all four feet land and push off together (the shipped jump's pattern,
  `library._bounce_gait`), over speed, takeoff speed, stance time and hind foothold.
- **leap**: the fore pair lands, then the hind pair, then a flight. The centre of mass is
  planned as a spring-mass model on each pair in turn: the pair's force, a half sine (or
  its square root, flatter), points from the pair's footholds through the centre of mass,
  as it must with a torso whose pitch inertia is this small (a pair 19 cm from the centre
  of mass, pushing the weight, would turn it by tens of radians a second), and the cycle is
  solved to repeat at the asked mean speed.

Prints, per pattern, the widest gap whose reference stays within every joint's limit, and
the least peak torque (over the limit) among the references whose gap is the hole's or
wider.
"""

import dataclasses
import itertools
import json
import os

import numpy as np
from absl import app, flags
from scipy.optimize import least_squares
from tqdm import tqdm

from tmt_dmc import characters
from tmt_dmc.motions import balance, dynamics, gait, library

FLAGS = flags.FLAGS
flags.DEFINE_string("json_out", None, "Where to write every reference's figures.")
flags.DEFINE_float("hole", 0.645, "The gap to clear, m.")
flags.DEFINE_integer("samples", 240, "Phases of the inverse-dynamics check.")

GRAVITY = 9.81
STEP = 5e-4  # s, the spring-mass model's integration step
HIP_X = 0.1881  # m, the hips ahead of and behind the torso's origin


def pair_stance(com, velocity, foot, peak, duration, flatness):
  """Integrates the centre of mass (x, z) over one pair's stance: the force peak *
  sin(pi t / T) ** flatness per unit mass, along the foot-to-centre-of-mass line. Returns
  the end state, the (position, velocity) path and the vertical impulse per unit mass."""
  path, impulse = [], 0.0
  for k in range(int(round(duration / STEP))):
    line = com - foot
    line = line / np.linalg.norm(line)
    force = peak * np.sin(np.pi * (k + 0.5) * STEP / duration) ** flatness
    impulse += force * line[1] * STEP
    velocity = velocity + (force * line - np.array([0.0, GRAVITY])) * STEP
    com = com + velocity * STEP
    path.append((com, velocity))
  return com, velocity, path, impulse


def ballistic(com, velocity, duration):
  path = []
  for _ in range(int(round(duration / STEP))):
    velocity = velocity + np.array([0.0, -GRAVITY]) * STEP
    com = com + velocity * STEP
    path.append((com, velocity))
  return com, velocity, path


def leap_cycle(unknowns, leap):
  """One leap cycle from the fore pair's touchdown: (end centre of mass, end velocity,
  path, the hind pair's share of the vertical impulse). `unknowns`: the touchdown's forward
  and vertical speeds and the two pairs' peak forces per unit mass."""
  forward, vertical, fore_peak, hind_peak = unknowns
  com, velocity = np.array([0.0, leap["height"]]), np.array([forward, vertical])
  # Each pair's footholds lie `offset` ahead of (fore) or behind (hind) its mid-stance
  # centre of mass, estimated from the touchdown's position and speed.
  foot = np.array([velocity[0] * leap["stance"] / 2 + leap["offset"], 0.0])
  com, velocity, fore, fore_impulse = pair_stance(
    com, velocity, foot, fore_peak, leap["stance"], leap["flatness"]
  )
  foot = np.array([com[0] + velocity[0] * leap["stance"] / 2 - leap["offset"], 0.0])
  com, velocity, hind, hind_impulse = pair_stance(
    com, velocity, foot, hind_peak, leap["stance"], leap["flatness"]
  )
  com, velocity, flight = ballistic(com, velocity, leap["period"] - 2 * leap["stance"])
  share = hind_impulse / (fore_impulse + hind_impulse)
  return com, velocity, fore + hind + flight, share


def solve_leap(leap):
  """The touchdown speeds and peak forces with which the cycle repeats at its mean speed."""

  def residual(unknowns):
    com, velocity, _, _ = leap_cycle(unknowns, leap)
    return [
      velocity[0] - unknowns[0],
      velocity[1] - unknowns[1],
      10.0 * (com[1] - leap["height"]),
      com[0] / leap["period"] - leap["speed"],
    ]

  start = [leap["speed"], -1.0, 3 * GRAVITY, 3 * GRAVITY]
  solution = least_squares(residual, start, bounds=([0, -5, 0, 0], [6, 5, 300, 300]))
  return solution.x, float(np.abs(solution.fun).max())


def leap_parameters(leap, com_offset=(0.0, 0.0), knots=60):
  """`GaitParameters` whose centre of mass follows the solved spring-mass cycle (the
  root's path is the centre of mass's less `com_offset`, its mean (x, z) in the root)."""
  unknowns, error = solve_leap(leap)
  _, _, path, share = leap_cycle(unknowns, leap)
  positions = np.array([state[0] for state in path])
  velocities = np.array([state[1] for state in path])
  picks = (np.arange(knots) * len(path)) // knots
  phases = ((picks + 1) * STEP / leap["period"]) % 1.0
  order = np.argsort(phases)
  feet = characters.get("quadruped").feet
  fore = {foot: foot.startswith("front") for foot in feet}
  offset = {True: leap["offset"] - HIP_X, False: HIP_X - leap["offset"]}
  params = gait.GaitParameters(
    name="jump",
    period=leap["period"],
    speed=leap["speed"],
    touchdown_phases={f: 0.0 if fore[f] else leap["stance"] / leap["period"] for f in feet},
    duty=leap["stance"] / leap["period"],
    swing_height=0.06,
    height_knots=[
      (phases[i], positions[picks[i], 1] - com_offset[1], velocities[picks[i], 1]) for i in order
    ],
    speed_knots=[(phases[i], velocities[picks[i], 0]) for i in order],
    foot_offsets={f: (offset[fore[f]] + com_offset[0], 0.0) for f in feet},
    balance_com=True,
    balance_pitch=True,
  )
  return params, error, share


def leap_gait(leap):
  """The leap's `Gait`, its footholds placed against the centre of mass's mean offset."""
  params, _, _ = leap_parameters(leap)
  first = gait.Gait(params)
  offsets = balance.centre_of_mass_offsets("quadruped", first.joint_angles(np.arange(200) / 200))
  mean = offsets.mean(axis=0)
  params, error, share = leap_parameters(leap, com_offset=(mean[0], mean[2]))
  return gait.Gait(params), {"solve_error": error, "hind_share": float(share)}


def bounce_gait(bounce):
  params = library._bounce_gait(
    "jump",
    bounce["stance"] + 2 * bounce["takeoff"] / GRAVITY,
    bounce["speed"],
    bounce["stance"],
    bounce["takeoff"],
    0.28,
    0.05,
  )
  feet = characters.get("quadruped").feet
  back = {f: (-bounce["hind_back"] if f.startswith("hind") else 0.0, 0.0) for f in feet}
  changes = dict(foot_offsets=back, balance_com=True, balance_pitch=True)
  return gait.Gait(dataclasses.replace(params, **changes)), {}


def flight_gap(cycle):
  """The gap a flight leaps, m: from the foremost foothold of the supports between one
  landing and the next takeoff to the hindmost of the next ones, a stride on (foot
  centres, as `planners.jump_footprint` measures it)."""
  phases = np.arange(960) / 960
  airborne = ~cycle.foot_contacts(phases).any(axis=-1)
  last = np.flatnonzero(airborne & ~np.roll(airborne, -1))[0]  # the flight's last phase
  landing = phases[(last + 1) % len(phases)]
  params = cycle.params
  footholds = []
  for i, (touchdown, duty) in enumerate(zip(params.touchdown_phases, params.duty, strict=True)):
    middle = landing + (touchdown - landing) % 1.0 + duty / 2
    footholds.append(cycle.foot_positions_world(np.array([middle]))[0, i, 0])
  return float(params.stride_length - (max(footholds) - min(footholds)))


def measure(cycle, extra, samples):
  summary = dynamics.reference_dynamics(cycle.motion(240), samples=samples).summary()
  torque = summary["peak_torque_ratio"]
  flight = summary["flight_residual_force_per_weight"]
  return {
    **extra,
    "gap_m": flight_gap(cycle),
    "stance_residual_per_weight": summary["stance_residual_force_per_weight"]["mean"],
    "flight_residual_per_weight": flight["mean"] if flight else None,
    "peak_torque_ratio": max(torque.values()),
    "worst_joint": max(torque, key=torque.get),
    "infeasible_fraction": summary["infeasible_fraction"],
  }


def grids():
  """(pattern, settings) of every reference measured."""
  for speed, takeoff, stance, back in itertools.product(
    (1.8, 2.1, 2.4, 2.7), (1.4, 1.6, 1.8, 2.0), (0.13, 0.16, 0.19, 0.22), (0.04, 0.08)
  ):
    yield "bounce", dict(speed=speed, takeoff=takeoff, stance=stance, hind_back=back)
  for speed, period, stance, flatness, offset in itertools.product(
    (2.0, 2.3), (0.42, 0.46, 0.5), (0.12, 0.14, 0.16, 0.18), (1.0, 0.5), (0.04, 0.08)
  ):
    if 2 * stance <= period - 0.05:
      yield (
        "leap",
        dict(
          speed=speed, period=period, stance=stance, flatness=flatness, offset=offset, height=0.27
        ),
      )


def summarise(rows, hole):
  out = {}
  for pattern in ("bounce", "leap"):
    mine = [r for r in rows if r["pattern"] == pattern and "error" not in r]
    within = [r["gap_m"] for r in mine if r["peak_torque_ratio"] <= 1.0]
    wide = [r["peak_torque_ratio"] for r in mine if r["gap_m"] >= hole]
    out[pattern] = {
      "references": len(mine),
      "out_of_reach": sum(1 for r in rows if r["pattern"] == pattern and "error" in r),
      "widest_gap_within_limits_m": max(within) if within else None,
      "least_torque_ratio_at_the_hole": min(wide) if wide else None,
    }
  return out


def main(argv):
  del argv
  rows = []
  for pattern, settings in tqdm(list(grids()), desc="references"):
    try:
      cycle, extra = (leap_gait if pattern == "leap" else bounce_gait)(settings)
      rows.append({"pattern": pattern, **settings, **measure(cycle, extra, FLAGS.samples)})
    except ValueError as error:  # a foot out of the leg's reach
      rows.append({"pattern": pattern, **settings, "error": str(error)})
  summary = summarise(rows, FLAGS.hole)
  for pattern, figures in summary.items():
    print(pattern, json.dumps(figures))
  if FLAGS.json_out:
    os.makedirs(os.path.dirname(os.path.abspath(FLAGS.json_out)), exist_ok=True)
    with open(FLAGS.json_out, "w") as f:
      json.dump({"hole_m": FLAGS.hole, "summary": summary, "references": rows}, f, indent=1)


if __name__ == "__main__":
  app.run(main)
