"""Throughput as ratios of the physics limit, each measured beside its own limit.

`python -m benchmarks.throughput` (its default `--workload=ratios`) runs this: at each
worlds count, the raw-physics limit (`mujoco.rollout` of standing worlds on the same
threads) is measured right before each figure it divides, so a drift of the machine's
speed between figures does not enter a ratio:

- **batched engine**: frames/s of `BatchedQuadrupedEnv` with a policy in the loop, pushes
  and resets, over the standing-world limit and over the limit of its own recorded
  workload (its states and controls replayed alone); for TorchRL's `Collector`, the
  `LeanCollector` and the pipelined one, with the untrained benchmark MLP and with the
  shipped trot template;
- **training**: PPO samples/s over whole iterations (collection and update), over the
  limit in frames/s;
- **population**: the tensor population's physics steps/s over the limit (the median round
  of `throughput.run_tensor_benchmark`).
"""

import os
import tempfile

import numpy as np

from benchmarks import throughput
from tmt_dmc import utils
from tmt_dmc.templates import ppo
from tmt_dmc.templates.config import PPOConfig, RunConfig, training_env

TARGETS = {
  "batched_to_limit": 0.75,
  "batched_to_workload_limit": 0.85,
  "training_to_limit": 0.5,
  "population_to_limit": 0.85,
}
COLLECTIONS = ("torchrl", "lean", "pipelined")
POLICIES = ("untrained", "template")


def _column(run_dir, name, key):
  import csv

  with open(os.path.join(run_dir, name, "scalars", f"{key}.csv")) as handle:
    return np.array([float(row[1]) for row in csv.reader(handle)])


def measure_training(num_worlds, threads, seconds, collection):
  """PPO on the trot from scratch for `seconds`: the median whole iteration's samples/s
  (collection and update; the first iteration, which pays for start-up, left out)."""
  config = PPOConfig(motion="trot", num_worlds=num_worlds)
  run = RunConfig(
    total_frames=10**12,
    max_hours=seconds / 3600.0,
    threads=threads,
    progress=False,
    collection=collection,
  )
  with tempfile.TemporaryDirectory() as run_dir:
    ppo.train(config, run_dir, run)
    collect = _column(run_dir, "trot", "time_collect_s")
    update = _column(run_dir, "trot", "time_update_s")
  steady = slice(1, None) if len(collect) > 1 else slice(None)
  per_iteration = num_worlds * config.steps_per_batch / (collect[steady] + update[steady])
  return {
    "samples_per_s": float(np.median(per_iteration)),
    "collect_s_median": float(np.median(collect[steady])),
    "update_s_median": float(np.median(update[steady])),
    "iterations": len(collect),
  }


def _limit_frames_per_s(walker, num_worlds, threads, seconds):
  steps = throughput.measure_rollout(*walker, num_worlds, threads, seconds)
  return steps / throughput.PHYSICS_STEPS_PER_FRAME


def _engine_round(walker, num_worlds, threads, seconds, policy):
  """One round of the engine at `policy`: per collector, frames/s and its ratios to the
  limit measured just before it and to the workload limit of the same round."""
  per_step = throughput.PHYSICS_STEPS_PER_FRAME
  measured = throughput.measure_batched(
    num_worlds,
    threads,
    seconds,
    policy_kind=policy,
    env_config=training_env(),
    limit=lambda: throughput.measure_rollout(*walker, num_worlds, threads, seconds),
  )
  if measured.get("batched_steps_per_s") is None:
    return {"error": measured.get("batched_error")}
  workload = measured["workload_limit_steps_per_s"] / per_step
  entry = {
    "workload_limit_frames_per_s": workload,
    "mean_episode_frames": measured["batched_mean_episode_frames"],
    "lean_time": measured["lean_time"],
    "pipelined_time": measured["pipelined_time"],
  }
  for collection, key in zip(COLLECTIONS, ("batched", "lean", "pipelined"), strict=True):
    rate = measured.get(f"{key}_steps_per_s")
    limit = measured[f"{key}_limit_steps_per_s"] / per_step if rate is not None else None
    frames = None if rate is None else rate / per_step
    entry[collection] = {
      "frames_per_s": frames,
      "limit_frames_per_s": limit,
      "to_limit": throughput._ratio(frames, limit),
      "to_workload_limit": throughput._ratio(frames, workload),
    }
  return entry


def _median_round(rounds):
  """The rounds' entry with, per collector, each figure's median over the rounds."""
  first = dict(rounds[0])
  for collection in COLLECTIONS:
    if first[collection]["frames_per_s"] is None:
      continue
    first[collection] = {
      name: float(np.median([r[collection][name] for r in rounds])) for name in first[collection]
    }
    first[collection]["rounds"] = [r[collection]["to_limit"] for r in rounds]
  first["workload_limit_frames_per_s"] = float(
    np.median([r["workload_limit_frames_per_s"] for r in rounds])
  )
  return first


def measure_engine(walker, num_worlds, threads, seconds, rounds):
  """Per policy, the batched engine's three collectors over their limits: the medians of
  `rounds` rounds, each ratio against a limit measured right before it."""
  out = {}
  for policy in POLICIES:
    measured = [_engine_round(walker, num_worlds, threads, seconds, policy) for _ in range(rounds)]
    failed = [m for m in measured if "error" in m]
    out[policy] = failed[0] if failed else _median_round(measured)
  return out


def measure_worlds(num_worlds, threads, seconds, train_seconds, rounds):
  """Every ratio at one worlds count."""
  walker = throughput.walker_model()
  engine = measure_engine(walker, num_worlds, threads, seconds, rounds)
  result = {"engine": engine, "training": {}}
  for collection in COLLECTIONS:
    limit = _limit_frames_per_s(walker, num_worlds, threads, seconds)
    measured = measure_training(num_worlds, threads, train_seconds, collection)
    measured["limit_frames_per_s"] = limit
    measured["to_limit"] = measured["samples_per_s"] / limit
    result["training"][collection] = measured
  population = throughput.run_tensor_benchmark(seconds, threads, num_worlds, rounds=rounds)
  result["population"] = {
    key: population[key]
    for key in ("limit_steps_per_s", "population_steps_per_s", "rounds", "population_vocabulary")
  }
  result["population"]["to_limit"] = population["ratio_population_to_limit"]
  return result


def summary(by_worlds):
  """Per worlds count, the best of each ratio and its verdict against `TARGETS`."""
  rows = {}
  for worlds, result in by_worlds.items():
    engine = result["engine"]
    best = {}
    for name in ("to_limit", "to_workload_limit"):
      candidates = [
        (engine[policy][collection][name], f"{policy}, {collection}")
        for policy in POLICIES
        if "error" not in engine[policy]
        for collection in COLLECTIONS
        if engine[policy][collection][name] is not None
      ]
      best[name] = max(candidates) if candidates else (None, "n/a")
    training = max((result["training"][c]["to_limit"], c) for c in COLLECTIONS)
    row = {
      "batched_to_limit": best["to_limit"],
      "batched_to_workload_limit": best["to_workload_limit"],
      "training_to_limit": training,
      "population_to_limit": (result["population"]["to_limit"], "population"),
    }
    rows[worlds] = {
      name: {
        "value": value,
        "by": by,
        "target": f">= {TARGETS[name]}",
        "meets_target": value is not None and value >= TARGETS[name],
      }
      for name, (value, by) in row.items()
    }
  return rows


def run(seconds, threads, worlds, train_seconds, rounds):
  """The whole ratios benchmark, JSON-ready."""
  threads = threads or utils.available_cores()
  by_worlds = {
    str(n): measure_worlds(int(n), threads, seconds, train_seconds, rounds) for n in worlds
  }
  return {
    "summary": summary(by_worlds),
    "by_worlds": by_worlds,
    "config": {
      "seconds": seconds,
      "train_seconds": train_seconds,
      "threads": threads,
      "worlds": [int(n) for n in worlds],
      "rounds": rounds,
      "workload": "ratios",
    },
    "machine": utils.machine_info(),
    "code_version": utils.code_version(),
  }


def format_table(results):
  """The ratios and, per worlds count, what gave each."""
  lines = [
    "Throughput as ratios of the raw-physics limit (mujoco.rollout of standing worlds on "
    f"{results['config']['threads']} threads, measured beside each figure)",
    f"machine: {results['machine']['cpu_model']}, {results['machine']['cpu_count']} CPUs",
    "",
    f"  {'worlds':>6}  {'ratio':<26} {'value':>7}  {'target':<7} {'':<4}  by",
  ]
  for worlds, rows in results["summary"].items():
    for name, row in rows.items():
      value = "n/a" if row["value"] is None else f"{row['value']:.3f}"
      verdict = "PASS" if row["meets_target"] else "FAIL"
      lines.append(
        f"  {worlds:>6}  {name:<26} {value:>7}  {row['target']:<7} {verdict:<4}  {row['by']}"
      )
  lines += ["", "  worlds  engine, medians of the rounds (frames/s; to limit, to workload limit)"]
  for worlds, result in results["by_worlds"].items():
    for policy, entry in result["engine"].items():
      if "error" in entry:
        lines.append(f"  {worlds:>6}  {policy}: unavailable: {entry['error']}")
        continue
      parts = [
        f"{c} {entry[c]['frames_per_s']:,.0f} (limit {entry[c]['limit_frames_per_s']:,.0f}; "
        f"{entry[c]['to_limit']:.2f}, {entry[c]['to_workload_limit']:.2f})"
        for c in COLLECTIONS
        if entry[c]["frames_per_s"] is not None
      ]
      lines.append(
        f"  {worlds:>6}  {policy:<9} workload limit "
        f"{entry['workload_limit_frames_per_s']:,.0f}: " + "; ".join(parts)
      )
      lean = entry["lean_time"]
      if lean:
        lines.append(
          f"  {'':>6}  {'':<9} lean: {lean['physics_share']:.0%} of the time in physics, "
          f"which ran at {lean['physics_frames_per_s']:,.0f} frames/s in the loop"
        )
    training = result["training"]
    parts = [
      f"{c} {training[c]['samples_per_s']:,.0f}/s ({training[c]['to_limit']:.2f}; collect "
      f"{training[c]['collect_s_median']:.2f} s, update {training[c]['update_s_median']:.2f} s)"
      for c in COLLECTIONS
    ]
    lines.append(f"  {worlds:>6}  training: " + "; ".join(parts))
  return "\n".join(lines)
