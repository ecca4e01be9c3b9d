r"""Template training throughput: PPO samples per hour, updates included, on this machine.

Trains a template from scratch for `--seconds` with `tmt_dmc.templates.train`'s own
settings (its flags apply: --motion, --num_worlds, --epochs, --minibatch, ...), once per
--modes setting, one after the other: `one_thread` (the update on one torch thread),
`sync` (the update on all cores while the physics threads wait: the default loop) and
`overlap` (the next batch collected while the update runs, `ppo.OverlappedCollection`,
as `--overlap` trains), `multiprocess` (`--backend=multiprocess`: `--collectors` worker
processes, each stepping its share of the worlds on one core, the update in the main
process), `torchrl` (sync, collected by TorchRL's `Collector` rather than the
`LeanCollector`, which gives the same batches) and `pipelined` (sync, the worlds in two
pipelined halves, `--collection=pipelined`). Before each run, the raw-physics limit
(`mujoco.rollout` of as many standing worlds on the same threads) is measured, and each
run's samples/s (updates included) is reported as a ratio of it (target 0.5). With `--rounds` above 1 the settings alternate, round after round, and each
setting's figure is the median over its rounds (this machine's neighbours move single
figures by a third). Reports samples/h over the whole run (start-up included) and per
iteration (the median), with the collect/update split (overlapped, "collect" is the wait
for the next batch). Target: 3e7 samples/h here.

Usage:
  python -m benchmarks.training --motion=trot --seconds=120 --json_out=benchmarks/results/templates/training_throughput.json
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import csv
import json
import tempfile

import numpy as np
import torch
from absl import app, flags

from benchmarks import throughput
from tmt_dmc import config as settings
from tmt_dmc import utils
from tmt_dmc.templates import ppo
from tmt_dmc.templates import train as train_cli  # noqa: F401 - its flags are this program's
from tmt_dmc.templates.config import PPOConfig, RunConfig

FLAGS = flags.FLAGS
flags.DEFINE_float("seconds", 120.0, "Wall-clock seconds of training per setting.")
flags.DEFINE_string("json_out", None, "Where to write the results as JSON.")
flags.DEFINE_list("modes", ["torchrl", "sync", "pipelined"], "Settings to run, in order.")
flags.DEFINE_integer("rounds", 1, "Times the --modes sequence runs, alternating.")
flags.DEFINE_float("limit_seconds", 3.0, "Seconds of the raw-physics limit before each run.")
MODES = ("one_thread", "sync", "overlap", "multiprocess", "torchrl", "pipelined")

TARGET_SAMPLES_PER_HOUR = 3e7
TARGET_RATIO_TO_LIMIT = 0.5


def _column(run_dir, name, key):
  with open(os.path.join(run_dir, name, "scalars", f"{key}.csv")) as f:
    return np.array([float(row[1]) for row in csv.reader(f)])


def measure(config, seconds, threads, update_threads, mode="sync"):
  """Trains `config` (a `PPOConfig`) for `seconds`; returns the figures of that run."""
  if mode == "overlap":
    config = config.replace(overlap=True)
  collection = {"torchrl": "torchrl", "pipelined": "pipelined"}.get(mode, "lean")
  run = RunConfig(
    total_frames=10**12,
    max_hours=seconds / 3600.0,
    threads=threads,
    progress=False,
    update_threads=update_threads,
    backend="multiprocess" if mode == "multiprocess" else "local",
    collectors=FLAGS.collectors,
    collection=collection,
  )
  with tempfile.TemporaryDirectory() as run_dir:
    payload = ppo.train(config, run_dir, run)
    collect = _column(run_dir, config.motion, "time_collect_s")
    update = _column(run_dir, config.motion, "time_update_s")
  frames_per_iteration = config.num_worlds * config.steps_per_batch
  # The first iteration pays for start-up (model compile, thread pools): left out of the
  # per-iteration figure, kept in the whole-run one.
  steady = slice(1, None) if len(collect) > 1 else slice(None)
  collect, update = collect[steady], update[steady]
  per_iteration = frames_per_iteration / (collect + update)
  metadata = payload["metadata"]
  return {
    "mode": mode,
    "collection": collection,
    "update_threads": update_threads,
    "samples": int(metadata["samples"]),
    "wall_s": float(metadata["wall_hours"]) * 3600.0,
    "samples_per_hour": float(metadata["samples_per_hour"]),
    "samples_per_hour_per_iteration_median": float(np.median(per_iteration) * 3600.0),
    "collect_s_median": float(np.median(collect)),
    "update_s_median": float(np.median(update)),
    "iterations": int(metadata["samples"]) // frames_per_iteration,
  }


def main(argv):
  if len(argv) > 1:
    raise app.UsageError(f"Unexpected arguments: {argv[1:]}")
  torch.set_num_threads(1)
  config = settings.from_flags(PPOConfig)
  cores = FLAGS.threads or utils.available_cores()
  unknown = sorted(set(FLAGS.modes) - set(MODES))
  if unknown:
    raise app.UsageError(f"--modes: unknown {unknown}; expected some of {list(MODES)}")
  if FLAGS.rounds < 1:
    raise app.UsageError(f"--rounds is at least 1, got {FLAGS.rounds}")
  walker = throughput.walker_model()
  runs = []
  for k in range(FLAGS.rounds):
    for mode in FLAGS.modes:
      limit = (
        throughput.measure_rollout(*walker, config.num_worlds, cores, FLAGS.limit_seconds)
        / throughput.PHYSICS_STEPS_PER_FRAME
      )
      update_threads = 1 if mode == "one_thread" else cores
      run = measure(config, FLAGS.seconds, FLAGS.threads, update_threads, mode)
      per_s = run["samples_per_hour_per_iteration_median"] / 3600.0
      runs.append(dict(run, round=k, limit_frames_per_s=limit, ratio_to_limit=per_s / limit))
  per_mode = {
    mode: float(
      np.median([r["samples_per_hour_per_iteration_median"] for r in runs if r["mode"] == mode])
    )
    for mode in FLAGS.modes
  }
  ratio_by_mode = {
    mode: float(np.median([r["ratio_to_limit"] for r in runs if r["mode"] == mode]))
    for mode in FLAGS.modes
  }
  best = max(per_mode.values())
  ratios = {
    f"{mode}_to_sync": per_mode[mode] / per_mode["sync"]
    for mode in per_mode
    if mode != "sync" and "sync" in per_mode
  }
  results = {
    "motion": config.motion,
    "config": config.to_dict(),
    "seconds_per_run": FLAGS.seconds,
    "rounds": FLAGS.rounds,
    "runs": runs,
    "samples_per_hour_by_mode": per_mode,
    "ratio_to_limit_by_mode": ratio_by_mode,
    "ratios": ratios,
    "targets": {
      "ratio_to_limit": f">= {TARGET_RATIO_TO_LIMIT}",
      "samples_per_hour": f">= {TARGET_SAMPLES_PER_HOUR:.0e} (absolute; superseded by the ratio)",
    },
    "meets_target": bool(max(ratio_by_mode.values()) >= TARGET_RATIO_TO_LIMIT),
    "meets_samples_per_hour": bool(best >= TARGET_SAMPLES_PER_HOUR),
    "machine": utils.machine_info(),
    "code_version": utils.code_version(),
  }
  print(json.dumps(results, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, results)
    print(f"\nwrote {FLAGS.json_out}")


if __name__ == "__main__":
  app.run(main)
