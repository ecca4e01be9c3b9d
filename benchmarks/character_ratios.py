"""The biped beside the dog, measured side by side in one run: raw physics of each walker
standing, and the batched engine's ratio to its own character's limit.

`python -m benchmarks.throughput --workload=characters`. Per round and character: the limit
(`mujoco.rollout` of standing worlds), then the batched engine (TorchRL's collector, the lean
one and the pipelined halves) on the character's stand with the benchmark's MLP acting
with a zero residual (the reference's PD targets hold either stand, so the worlds stay up
and resets are rare), each against a limit measured right before it. Rounds alternate the
characters, so a slow moment of the machine weighs on both.
"""

import numpy as np

from benchmarks import throughput
from tmt_dmc import characters, utils

CASES = (("quadruped", "stand"), ("biped", "biped_stand"))
COLLECTIONS = ("torchrl", "lean", "pipelined")
_KEYS = dict(zip(COLLECTIONS, ("batched", "lean", "pipelined"), strict=True))


def measure_round(character, motion, num_worlds, threads, seconds):
  """One character's raw physics (steps/s) and engine ratios, each against its limit."""
  walker = throughput.walker_model(characters.get(character))
  measured = throughput.measure_batched(
    num_worlds,
    threads,
    seconds,
    policy_kind="reference",
    limit=lambda: throughput.measure_rollout(*walker, num_worlds, threads, seconds),
    motion=motion,
  )
  if measured.get("batched_steps_per_s") is None:
    return {"error": measured.get("batched_error")}
  out = {"limit_steps_per_s": measured["batched_limit_steps_per_s"]}
  for collection, key in _KEYS.items():
    rate = measured.get(f"{key}_steps_per_s")
    out[f"{collection}_to_limit"] = throughput._ratio(rate, measured[f"{key}_limit_steps_per_s"])
  out["workload_limit_steps_per_s"] = measured["workload_limit_steps_per_s"]
  return out


def run(seconds, threads, num_worlds, rounds):
  """Every round of both characters, their medians and the biped's physics cost."""
  threads = threads or utils.available_cores()
  rounds_by = {character: [] for character, _ in CASES}
  for _ in range(rounds):
    for character, motion in CASES:
      rounds_by[character].append(measure_round(character, motion, num_worlds, threads, seconds))
  medians = {}
  for character, measured in rounds_by.items():
    failed = [m for m in measured if "error" in m]
    if failed:
      medians[character] = failed[0]
      continue
    medians[character] = {
      name: float(np.median([m[name] for m in measured if m[name] is not None]))
      for name in measured[0]
      if any(m[name] is not None for m in measured)
    }
  biped, dog = medians["biped"], medians["quadruped"]
  relative = None
  if "error" not in biped and "error" not in dog:
    relative = biped["limit_steps_per_s"] / dog["limit_steps_per_s"]
  return {
    "medians": medians,
    "rounds": rounds_by,
    "biped_physics_to_dog": relative,
    "target": {"engine_to_limit": f">= {throughput.TARGETS['ratio_batched_to_limit'][1]}"},
    "config": {
      "seconds": seconds,
      "threads": threads,
      "num_worlds": num_worlds,
      "rounds": rounds,
      "cases": [list(case) for case in CASES],
      "workload": "characters",
    },
    "machine": utils.machine_info(),
    "code_version": utils.code_version(),
  }


def format_table(results):
  """Each character's limit and engine ratios, and the biped's physics against the dog's."""
  config = results["config"]
  lines = [
    f"Characters side by side: {config['num_worlds']} worlds standing, {config['threads']} "
    f"threads, medians of {config['rounds']} rounds",
    f"  {'character':<10} {'limit steps/s':>14}  " + "  ".join(f"{c:>9}" for c in COLLECTIONS),
  ]
  for character, entry in results["medians"].items():
    if "error" in entry:
      lines.append(f"  {character:<10} unavailable: {entry['error']}")
      continue
    ratios = "  ".join(f"{entry.get(f'{c}_to_limit', float('nan')):>9.2f}" for c in COLLECTIONS)
    lines.append(f"  {character:<10} {entry['limit_steps_per_s']:>14,.0f}  {ratios}")
  relative = results["biped_physics_to_dog"]
  shown = "n/a" if relative is None else f"{relative:.2f}"
  target = results["target"]["engine_to_limit"]
  lines.append(f"  biped physics / dog physics: {shown}; engine to limit, target {target}")
  return "\n".join(lines)
