"""Motion fidelity: does a template move like its reference? Footfalls, duty, flight, slip.

Measured on unpushed worlds at the nominal directive and over the directive range (its
low, nominal and high forward speed, no turn), after a warm-up second, per foot of the
motion's character:

- `contact_iou`: agreement of the foot's contacts with the reference's schedule at the
  same phases, as intersection over union of stance (1 when both never touch).
- `duty`, `reference_duty`, `duty_error`: fraction of time in contact, the reference's,
  and |difference|; `flight`, `reference_flight`, `flight_error` the same for no foot down.
- `stance_breaks`: lifts and retouches inside the reference's stance, per foot per
  cycle: a gap in contact, between two contacts, with at least half its steps in the
  reference's stance (a normal swing lies mostly in the reference's swing), in which the
  foot's lowest point rose above the ground. `touch_gaps` counts the same gaps whether
  or not the foot rose: a loaded foot sinks about 2 mm into MuJoCo's soft contact, and a
  foot that unloads there reads no touch while it stays in the ground (no bar: no lift).
- `slip_cm`: horizontal travel of the foot's material contact point (the foot sphere's
  lowest point, followed as a point of the foot from one control step to the next) while
  the foot stays in contact, cm per stance. The sphere's centre would also count its
  rolling (2.3 cm radius: about 1 cm over a stance), which leaves no mark on the ground.
- `contact_lag_ms`, `contact_iou_at_lag` (no bars): per foot, the time shift of the
  reference's schedule, in whole control steps up to `MAX_LAG_STEPS`, at which the
  contacts agree with it best (positive: the template's foot touches down and lifts off
  later than the reference's), and the IoU there. A lag says a foot keeps the reference's
  rhythm a step off; a low IoU at the best lag says the stance itself is too long or too
  short, or broken.
- `asymmetry`: per metric, the largest left-right difference over the character's
  mirrored feet (`Character.mirror_feet`), less the reference's own difference for duty;
  slip's difference is taken as a fraction of the larger of the bar and the pair's mean.

`BARS` holds the bars of issue 31; `passes` says which a measurement meets. Contacts
are the engine's foot touch sensors; foot poses come from MuJoCo's kinematics of each
world's exact state.
"""

import mujoco
import numpy as np

from tmt_dmc import characters
from tmt_dmc.sim import env as sim_env
from tmt_dmc.sim import physics as sim_physics

# Bars (issue 31): per foot, and the largest left-right asymmetry of each metric.
MIN_CONTACT_IOU = 0.85
MAX_DUTY_ERROR = 0.05
MAX_FLIGHT_ERROR = 0.05
MAX_STANCE_BREAKS = 0.05  # per foot per cycle
MAX_SLIP_CM = 1.5  # per stance
MAX_ASYMMETRY = 0.05
BARS = {
  "contact_iou": MIN_CONTACT_IOU,
  "duty_error": MAX_DUTY_ERROR,
  "flight_error": MAX_FLIGHT_ERROR,
  "stance_breaks": MAX_STANCE_BREAKS,
  "slip_cm": MAX_SLIP_CM,
  "asymmetry": MAX_ASYMMETRY,
}
ASYMMETRIC_METRICS = ("contact_iou", "duty", "stance_breaks", "slip_cm")
MAX_LAG_STEPS = 4  # 0.1 s at the 40 Hz control rate
LAG_TOLERANCE = 0.01  # of IoU: what a lag must gain to count


def _flat(flags):
  """(T, N, F) flags as (T, N * F) booleans: one series per world and foot."""
  flags = np.asarray(flags, dtype=bool)
  return flags.reshape(flags.shape[0], -1)


def contact_iou(contacts, reference):
  """Per foot, intersection over union of stance of (T, N, F) contacts and reference."""
  contacts, reference = np.asarray(contacts, bool), np.asarray(reference, bool)
  both = (contacts & reference).sum(axis=(0, 1))
  either = (contacts | reference).sum(axis=(0, 1))
  return np.where(either > 0, both / np.maximum(either, 1), 1.0)


def contact_lag(contacts, reference, max_steps=MAX_LAG_STEPS):
  """Per foot of (T, N, F) contacts and reference: the lag in steps (-max_steps to
  max_steps; positive: the contacts come later) that maximises the contact IoU (the
  smallest within `LAG_TOLERANCE` of the best), and the IoU at it."""
  contacts, reference = np.asarray(contacts, bool), np.asarray(reference, bool)
  steps = int(max_steps)
  if not 0 <= 2 * steps < len(contacts):
    raise ValueError(f"max_steps must be in [0, {(len(contacts) - 1) // 2}]; got {max_steps}")
  lags = sorted(range(-steps, steps + 1), key=abs)
  # Every lag compares the same reference steps (a window `steps` in from each end), with
  # the contacts `lag` steps later: equal agreement ties exactly.
  window = reference[steps : len(reference) - steps]
  scores = []
  for lag in lags:
    scores.append(contact_iou(contacts[steps + lag : len(contacts) - steps + lag], window))
  scores = np.stack(scores)  # (lags, F)
  # The smallest |lag| within LAG_TOLERANCE of the best: the window's ends cut a shifted
  # stance differently, so a lag that mends nothing can still score a little higher.
  best = (scores >= scores.max(axis=0) - LAG_TOLERANCE).argmax(axis=0)
  return np.asarray(lags)[best], scores[best, np.arange(scores.shape[1])]


def duty(contacts):
  """Per foot, the fraction of (T, N, F) steps in contact."""
  return np.asarray(contacts, bool).mean(axis=(0, 1))


def flight(contacts):
  """The fraction of (T, N) steps with no foot of (T, N, F) contacts down."""
  return float((~np.asarray(contacts, bool).any(axis=-1)).mean())


def _runs(series):
  """(starts, ends) of the runs of True in a 1-d boolean series (ends exclusive)."""
  padded = np.concatenate([[False], series, [False]]).astype(np.int8)
  edges = np.diff(padded)
  return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _breaks(contacts, reference, heights=None):
  """(series, start, end) of every gap in contact between two contacts with at least half
  its steps in the reference's stance and, given (T, N, F) `heights`, in which the foot's
  lowest point rose above the ground; series index world * F + foot of `_flat`."""
  flat, ref = _flat(contacts), _flat(reference)
  lifted = None if heights is None else np.asarray(heights, float).reshape(len(flat), -1)
  for series in range(flat.shape[1]):
    starts, ends = _runs(~flat[:, series])
    for start, end in zip(starts, ends, strict=True):
      if start == 0 or end == len(flat):
        continue  # not between two contacts: the measured window cut it
      if 2 * ref[start:end, series].sum() < end - start:
        continue
      if lifted is None or lifted[start:end, series].max() > 0.0:
        yield series, start, end


def stance_break_counts(contacts, reference, heights=None):
  """Per foot, the count over all worlds of gaps in contact (between two contacts) with
  at least half their steps in the reference's stance; given (T, N, F) `heights` (m of
  each foot's lowest point above the ground), only those in which the foot rose."""
  count = np.asarray(contacts).shape[-1]
  breaks = np.zeros(_flat(contacts).shape[1], dtype=np.int64)
  for series, _, _ in _breaks(contacts, reference, heights):
    breaks[series] += 1
  return breaks.reshape(-1, count).sum(axis=0)


def stance_break_lift_mm(contacts, reference, heights):
  """Per foot, the median over its touch gaps in the reference's stance (breaks or not) of
  how high the foot's lowest point rose during the gap, mm above the ground (None without
  gaps): whether the gaps are lifts a viewer sees or a foot unloading in the ground (a
  loaded foot sinks about 2 mm into MuJoCo's soft contact).

  heights: (T, N, F) metres of each foot's lowest point above the ground after each step.
  """
  count = np.asarray(contacts).shape[-1]
  flat_heights = np.asarray(heights, float).reshape(len(heights), -1)
  lifts = [[] for _ in range(count)]
  for series, start, end in _breaks(contacts, reference):
    lifts[series % count].append(flat_heights[start:end, series].max())
  return [round(1e3 * float(np.median(x)), 2) if x else None for x in lifts]


def stance_breaks(contacts, reference, cycles, heights=None):
  """Per foot, stance breaks per cycle: `stance_break_counts` over `cycles` (the whole
  cycles all worlds measured, summed)."""
  return stance_break_counts(contacts, reference, heights) / max(float(cycles), 1e-9)


def stance_counts(contacts):
  """Per foot, the number of stances (runs of contact) over all worlds."""
  flat = _flat(contacts)
  rising = flat[1:] & ~flat[:-1]
  per_series = rising.sum(axis=0) + flat[0]
  return per_series.reshape(-1, np.asarray(contacts).shape[-1]).sum(axis=0)


def slip_cm(displacements, contacts):
  """Per foot, cm of horizontal travel per stance.

  Args:
    displacements: (T, N, F, 2) metres the contact point moved over the step ending at
      t (entry 0 unused); counted where the foot is in contact at both ends.
    contacts: (T, N, F) flags.
  """
  contacts = np.asarray(contacts, bool)
  held = contacts[1:] & contacts[:-1]
  travel = np.linalg.norm(np.asarray(displacements)[1:], axis=-1)
  total = np.where(held, travel, 0.0).sum(axis=(0, 1))
  return 100.0 * total / np.maximum(stance_counts(contacts), 1)


def mirror_pairs(character):
  """(left, right) foot indices of `character.mirror_feet`."""
  index = {name: k for k, name in enumerate(character.feet)}
  return tuple((index[left], index[right]) for left, right in character.mirror_feet)


def asymmetry(values, pairs, reference=None, scale=None):
  """Largest |left - right| over `pairs` of per-foot `values` (less the reference's own
  difference where given; over max(scale, pair mean) where `scale` is given); 0 when
  there are no pairs."""
  values = np.asarray(values, float)
  worst = 0.0
  for left, right in pairs:
    difference = values[left] - values[right]
    if reference is not None:
      difference -= reference[left] - reference[right]
    difference = abs(difference)
    if scale is not None:
      difference /= max(scale, 0.5 * (values[left] + values[right]))
    worst = max(worst, float(difference))
  return worst


def metrics(
  contacts, reference, displacements, cycles, pairs, heights=None, timestep=sim_env.CONTROL_TIMESTEP
):
  """Every fidelity figure of one set of (T, N, F) contacts against the reference's
  schedule, with (T, N, F, 2) contact-point displacements over `cycles` whole cycles.
  With (T, N, F) heights of the feet's lowest points, a stance break is a gap in which the
  foot rose, and `touch_gaps` and `break_lift_mm` (no bars) say what the other gaps are;
  without, every gap in the reference's stance is a break. `timestep`: seconds between
  two of the T steps (for `contact_lag_ms`)."""
  reference = np.asarray(reference, bool)
  per_foot = {
    "contact_iou": contact_iou(contacts, reference),
    "duty": duty(contacts),
    "reference_duty": duty(reference),
    "stance_breaks": stance_breaks(contacts, reference, cycles, heights),
    "slip_cm": slip_cm(displacements, contacts),
  }
  per_foot["duty_error"] = np.abs(per_foot["duty"] - per_foot["reference_duty"])
  result = {name: values.round(4).tolist() for name, values in per_foot.items()}
  lag, iou_at_lag = contact_lag(contacts, reference, min(MAX_LAG_STEPS, (len(reference) - 1) // 2))
  result["contact_lag_ms"] = [round(1000.0 * float(timestep) * int(k), 1) for k in lag]
  result["contact_iou_at_lag"] = iou_at_lag.round(4).tolist()
  result["flight"] = round(flight(contacts), 4)
  result["reference_flight"] = round(flight(reference), 4)
  result["flight_error"] = round(abs(result["flight"] - result["reference_flight"]), 4)
  result["asymmetry"] = {
    name: round(
      asymmetry(
        per_foot[name],
        pairs,
        reference=per_foot["reference_duty"] if name == "duty" else None,
        scale=MAX_SLIP_CM if name == "slip_cm" else None,
      ),
      4,
    )
    for name in ASYMMETRIC_METRICS
  }
  if heights is not None:
    gaps = stance_breaks(contacts, reference, cycles)
    result["touch_gaps"] = gaps.round(4).tolist()
    result["break_lift_mm"] = stance_break_lift_mm(contacts, reference, heights)
  result["cycles"] = round(float(cycles), 2)
  return result


def worst(measured):
  """The figure each bar judges, from one `metrics` dict: the lowest contact IoU, the
  largest duty error, flight error, stance breaks, slip and asymmetry."""
  return {
    "contact_iou": min(measured["contact_iou"]),
    "duty_error": max(measured["duty_error"]),
    "flight_error": measured["flight_error"],
    "stance_breaks": max(measured["stance_breaks"]),
    "slip_cm": max(measured["slip_cm"]),
    "asymmetry": max(measured["asymmetry"].values()),
  }


def passes(figures):
  """Per bar, whether `worst` figures meet it."""
  return {
    name: bool(value >= BARS[name] if name == "contact_iou" else value <= BARS[name])
    for name, value in figures.items()
  }


def worst_over(figures):
  """The worst of several `worst` dicts, bar by bar."""
  return {name: (min if name == "contact_iou" else max)(f[name] for f in figures) for name in BARS}


class FootPoses:
  """Each world's foot geom positions and orientations from its exact MuJoCo state."""

  def __init__(self, model, character):
    names = [model.geom(k).name for k in range(model.ngeom)]
    self.geoms = []
    for geom in character.foot_geoms:
      found = [k for k, name in enumerate(names) if name.split("/")[-1] == geom]
      if len(found) != 1:
        raise ValueError(f"character {character.name!r}: foot geom {geom!r} not found once")
      self.geoms.append(found[0])
    self.model, self.data = model, mujoco.MjData(model)
    self.radius = character.foot_radius

  def __call__(self, states):
    """(N, F, 3) positions and (N, F, 3, 3) rotations of the foot geoms of (N, S) states."""
    positions = np.empty((len(states), len(self.geoms), 3))
    rotations = np.empty((len(states), len(self.geoms), 3, 3))
    for world, state in enumerate(states):
      mujoco.mj_setState(self.model, self.data, state, sim_physics.STATE_SPEC)
      mujoco.mj_kinematics(self.model, self.data)
      positions[world] = self.data.geom_xpos[self.geoms]
      rotations[world] = self.data.geom_xmat[self.geoms].reshape(-1, 3, 3)
    return positions, rotations

  def contact_point_motion(self, before, after):
    """(N, F, 2) horizontal travel, from pose `before` to pose `after`, of the point of
    each foot that was lowest (the sphere's bottom) at `before`."""
    (p0, r0), (p1, r1) = before, after
    down = np.array([0.0, 0.0, -self.radius])
    local = np.einsum("nfji,j->nfi", r0, down)  # in the foot's frame at `before`
    moved = p1 + np.einsum("nfij,nfj->nfi", r1, local)
    return (moved - (p0 + down))[..., :2]


def directives(motion):
  """(name, forward speed) of the directives measured: the range's low, nominal and high
  speed (no turn), or the nominal alone for a motion standing still."""
  low, high = sim_env.directive_range(motion)
  if motion.speed <= 0.0:
    return (("nominal", 0.0),)
  return (("low", float(low[0])), ("nominal", float(motion.speed)), ("high", float(high[0])))


def _rollout(template, speeds, worlds, seconds, warmup, seed):
  """Unpushed worlds (`worlds` per speed) from random reference phases; per measured step
  the (T, W, F) contacts, reference contacts, contact-point displacements and heights of
  the feet's lowest points, and the (W,) speed index and alive flags of each world."""
  from tmt_dmc.sim.switching import SwitchingWorlds

  motion = template.motion
  count = worlds * len(speeds)
  sim = SwitchingWorlds((motion,), count, seed=seed, action_scale=template.action_scale)
  try:
    rng = np.random.default_rng(seed)
    which = np.repeat(np.arange(len(speeds)), worlds)
    directive = np.stack([np.asarray(speeds)[which], np.zeros(count)], -1)
    sim.reset_to_reference(
      np.arange(count), np.zeros(count, int), rng.random(count), directive, 0.02
    )
    poses = FootPoses(sim.model, sim.character)
    skip, steps = round(warmup / sim.control_timestep), round(seconds / sim.control_timestep)
    contacts, reference, moved, heights = [], [], [], []
    alive = np.ones(count, dtype=bool)
    pose = poses(sim.physics.state)
    for step in range(skip + steps):
      result = sim.step(template.act(sim.observe()), measure="none")
      alive &= ~(result["fell"] | result["diverged"])
      new_pose = poses(sim.physics.state) if step >= skip - 1 else None
      if step >= skip:
        contacts.append(result["contacts"])
        reference.append(motion.foot_contacts(sim.phase, sim.directive[:, 0]))
        moved.append(poses.contact_point_motion(pose, new_pose))
        heights.append(new_pose[0][..., 2] - poses.radius)
      pose = new_pose
  finally:
    sim.close()
  recorded = (contacts, reference, moved, heights)
  return (*map(np.stack, recorded), which, alive)


def measure(template, worlds=16, seconds=4.0, warmup=1.0, seed=0):
  """Fidelity of an unpushed template over its directives (see the module docstring).

  Returns {"directives": [{name, speed, alive_rate, metrics, worst, passes}, ...],
  "nominal": the nominal directive's passes, "worst_over_range": worst figures and
  passes, "bars": BARS}. Worlds that fall are left out of the metrics.
  """
  if int(worlds) < 1 or not seconds > 0 or not warmup >= 0:
    raise ValueError(
      f"fidelity needs worlds >= 1, seconds > 0, warmup >= 0; got {worlds}, {seconds}, {warmup}"
    )
  motion = template.motion
  character = characters.get(motion.character)
  named = directives(motion)
  contacts, reference, moved, heights, which, alive = _rollout(
    template, [speed for _, speed in named], int(worlds), seconds, warmup, seed
  )
  rows = []
  for k, (name, speed) in enumerate(named):
    kept = (which == k) & alive
    row = {"name": name, "speed": round(speed, 4), "alive_rate": float(alive[which == k].mean())}
    if kept.any():
      cycles = kept.sum() * len(contacts) * sim_env.CONTROL_TIMESTEP / motion.period
      row["metrics"] = metrics(
        contacts[:, kept],
        reference[:, kept],
        moved[:, kept],
        cycles,
        mirror_pairs(character),
        heights=heights[:, kept],
      )
      row["worst"] = worst(row["metrics"])
      row["passes"] = passes(row["worst"])
    rows.append(row)
  measured = [row["worst"] for row in rows if "worst" in row]
  over = worst_over(measured) if measured else None
  nominal = next(row for row in rows if row["name"] == "nominal")
  return {
    "feet": list(character.feet),
    "worlds_per_directive": int(worlds),
    "seconds": float(seconds),
    "warmup": float(warmup),
    "directives": rows,
    "nominal": nominal.get("passes"),
    "worst_over_range": {"worst": over, "passes": passes(over) if over else None},
    "bars": dict(BARS),
  }


COLUMNS = (
  ("contact_iou", "contact IoU (lowest foot)"),
  ("duty_error", "duty error (largest)"),
  ("flight_error", "flight error"),
  ("stance_breaks", "stance breaks / foot / cycle"),
  ("slip_cm", "slip cm / stance"),
  ("asymmetry", "asymmetry"),
)


def summary_markdown(by_motion):
  """A markdown table of {motion: `measure` result}: per motion its nominal directive's
  figures and the worst over the range, ✗ where a figure misses its bar."""

  def cells(figures):
    marks = passes(figures)
    return [f"{figures[name]:.4g}{'' if marks[name] else ' ✗'}" for name, _ in COLUMNS]

  lines = [
    "| motion | directive | " + " | ".join(title for _, title in COLUMNS) + " |",
    "|---|---|" + "---|" * len(COLUMNS),
  ]
  for motion, result in by_motion.items():
    nominal = next(row for row in result["directives"] if row["name"] == "nominal")
    speeds = ", ".join(f"{row['speed']:g}" for row in result["directives"])
    rows = [("nominal", nominal.get("worst"))]
    if len(result["directives"]) > 1:
      rows.append((f"worst of {speeds} m/s", result["worst_over_range"]["worst"]))
    for label, figures in rows:
      shown = cells(figures) if figures else ["fell"] * len(COLUMNS)
      lines.append(f"| {motion} | {label} | " + " | ".join(shown) + " |")
  return "\n".join(lines) + "\n"
