"""Smoke test of the throughput benchmark: its main path, with tiny settings."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from tmt_dmc import utils
from tmt_dmc.templates import checkpoint

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

STEP_RATE_KEYS = (
  "limit_steps_per_s",
  "naive_steps_per_s",
  "walker_raw_steps_per_s",
  "suite_quadruped_raw_steps_per_s",
  "suite_quadruped_rollout_steps_per_s",
  "ratio_suite_to_walker",
)


def _run_benchmark(*args, timeout=120):
  env = dict(os.environ, OMP_NUM_THREADS="1")
  return subprocess.run(
    [sys.executable, "-m", "benchmarks.throughput", *args],
    cwd=REPO_ROOT,
    env=env,
    capture_output=True,
    text=True,
    timeout=timeout,
  )


@pytest.fixture(scope="module")
def results(tmp_path_factory):
  json_out = tmp_path_factory.mktemp("throughput") / "throughput.json"
  completed = _run_benchmark(
    "--workload=env", "--seconds=0.05", "--num_worlds=4", "--threads=2", f"--json_out={json_out}"
  )
  assert completed.returncode == 0, completed.stderr[-3000:]
  assert "ratio_batched_to_limit" in completed.stdout  # the printed table
  with open(json_out) as json_file:
    return json.load(json_file)


def test_json_has_positive_rates(results):
  for key in STEP_RATE_KEYS:
    assert isinstance(results[key], float), key
    assert results[key] > 0, key


def test_batched_is_measured(results):
  # The batched engine runs on this machine: a missing rate is a failure, not an excuse.
  batched = results["batched_steps_per_s"]
  assert batched is not None and batched > 0, results.get("batched_error")
  assert "batched_error" not in results
  assert results["ratio_batched_to_limit"] == pytest.approx(batched / results["limit_steps_per_s"])
  assert results["ratio_batched_to_naive"] == pytest.approx(batched / results["naive_steps_per_s"])


def test_a_broken_batched_env_is_reported_not_hidden(results, monkeypatch):
  """The failure path: the error is recorded, the ratios are n/a, the table says why. In
  this process: the benchmark defines its flags only when run as a program."""
  from benchmarks import throughput
  from tmt_dmc import sim

  class Broken:
    def __init__(self, *args, **kwargs):
      raise RuntimeError("no engine here")

  monkeypatch.setattr(sim, "BatchedQuadrupedEnv", Broken)
  measured = throughput.measure_batched(num_worlds=2, threads=1, seconds=0.01)
  assert measured == {
    "batched_steps_per_s": None,
    "batched_error": "RuntimeError: no engine here",
  }
  assert throughput._ratio(measured["batched_steps_per_s"], results["limit_steps_per_s"]) is None
  table = throughput.format_table({**results, **measured, "ratio_batched_to_limit": None})
  assert "(b) unavailable: RuntimeError: no engine here" in table
  assert re.search(r"ratio_batched_to_limit +n/a +>= 0.75 +n/a", table)


def test_json_records_machine_and_config(results):
  machine = results["machine"]
  for key in ("cpu_count", "platform", "torch", "mujoco", "date"):
    assert machine[key], key
  assert machine["torch_num_threads"] == 1
  assert results["config"]["num_worlds"] == 4
  assert results["config"]["threads"] == 2


@pytest.mark.skipif(
  not all(os.path.exists(checkpoint.shipped_path(m)) for m in ("trot", "canter", "jump")),
  reason="the population and the template policy run the shipped templates",
)
def test_ratios_workload_reports_every_ratio_beside_its_limit(tmp_path):
  """The default run: engine, training and population as ratios of the physics limit."""
  out = tmp_path / "ratios.json"
  completed = _run_benchmark(
    "--worlds=4",
    "--seconds=0.1",
    "--train_seconds=0.5",
    "--rounds=2",
    "--threads=2",
    f"--json_out={out}",
    timeout=240,
  )
  assert completed.returncode == 0, completed.stderr[-3000:]
  results = json.loads(out.read_text())
  names = {"batched_to_limit", "batched_to_workload_limit", "training_to_limit"}
  names.add("population_to_limit")
  rows = results["summary"]["4"]
  assert set(rows) == names
  for name in names:
    assert rows[name]["value"] > 0, name
    assert rows[name]["meets_target"] == (rows[name]["value"] >= ratios_targets()[name])
    assert name in completed.stdout
  measured = results["by_worlds"]["4"]
  for policy in ("untrained", "template"):
    entry = measured["engine"][policy]
    for collection in ("torchrl", "lean", "pipelined"):
      figures = entry[collection]
      # Each round's ratio is against a limit measured just before it; the figure is the
      # median of the rounds.
      assert len(figures["rounds"]) == 2
      assert figures["to_limit"] == pytest.approx(float(np.median(figures["rounds"])))
      assert figures["frames_per_s"] > 0 and figures["limit_frames_per_s"] > 0
      assert figures["to_workload_limit"] > 0
    assert 0 < entry["lean_time"]["physics_share"] < 1
  best = max(
    measured["engine"][p][c]["to_limit"]
    for p in ("untrained", "template")
    for c in ("torchrl", "lean", "pipelined")
  )
  assert rows["batched_to_limit"]["value"] == best
  for collection, run in measured["training"].items():
    assert run["to_limit"] == pytest.approx(run["samples_per_s"] / run["limit_frames_per_s"])
    assert run["iterations"] >= 1, collection
  population = measured["population"]
  assert len(population["rounds"]["ratio_population_to_limit"]) == 2
  assert population["to_limit"] in population["rounds"]["ratio_population_to_limit"]


def ratios_targets():
  return {
    "batched_to_limit": 0.75,
    "batched_to_workload_limit": 0.85,
    "training_to_limit": 0.5,
    "population_to_limit": 0.85,
  }


def test_characters_workload_measures_the_biped_beside_the_dog(tmp_path):
  out = tmp_path / "characters.json"
  completed = _run_benchmark(
    "--workload=characters",
    "--num_worlds=4",
    "--seconds=0.05",
    "--rounds=1",
    "--threads=2",
    f"--json_out={out}",
    timeout=240,
  )
  assert completed.returncode == 0, completed.stderr[-3000:]
  results = json.loads(out.read_text())
  for character in ("quadruped", "biped"):
    entry = results["medians"][character]
    assert entry["limit_steps_per_s"] > 0, character
    for collection in ("torchrl", "lean", "pipelined"):
      assert entry[f"{collection}_to_limit"] > 0, (character, collection)
  dog, biped = (results["medians"][c]["limit_steps_per_s"] for c in ("quadruped", "biped"))
  assert results["biped_physics_to_dog"] == pytest.approx(biped / dog)
  assert "biped physics / dog physics" in completed.stdout


def test_training_benchmark_reports_samples_per_hour(tmp_path):
  out = tmp_path / "training.json"
  completed = subprocess.run(
    [
      sys.executable,
      "-m",
      "benchmarks.training",
      "--motion=trot",
      "--num_worlds=8",
      "--steps_per_batch=8",
      "--epochs=1",
      "--minibatch=32",
      "--threads=2",
      "--seconds=0.1",
      "--limit_seconds=0.05",
      "--modes=one_thread,sync,overlap,torchrl,pipelined",
      f"--json_out={out}",
    ],
    cwd=REPO_ROOT,
    env=dict(os.environ, OMP_NUM_THREADS="1"),
    capture_output=True,
    text=True,
    timeout=240,
  )
  assert completed.returncode == 0, completed.stderr[-2000:]
  results = json.loads(out.read_text())
  # One run per mode, one after the other: the update on one thread, on both cores,
  # overlapped with the collection, collected by TorchRL's Collector, and pipelined (the
  # worker processes' backend has a training test of its own).
  modes = ["one_thread", "sync", "overlap", "torchrl", "pipelined"]
  assert [run["mode"] for run in results["runs"]] == modes
  assert [run["update_threads"] for run in results["runs"]] == [1, 2, 2, 2, 2]
  collections = ["lean", "lean", "lean", "torchrl", "pipelined"]
  assert [run["collection"] for run in results["runs"]] == collections
  for run in results["runs"]:
    assert run["samples"] >= 64 and run["samples_per_hour"] > 0
    assert run["collect_s_median"] > 0 and run["update_s_median"] > 0
    # The ratio is of this run's own limit, measured just before it.
    per_s = run["samples_per_hour_per_iteration_median"] / 3600.0
    assert run["ratio_to_limit"] == pytest.approx(per_s / run["limit_frames_per_s"])
  assert set(results["samples_per_hour_by_mode"]) == set(modes)
  assert set(results["ratio_to_limit_by_mode"]) == set(modes)
  assert set(results["ratios"]) == {f"{m}_to_sync" for m in modes if m != "sync"}
  assert all(ratio > 0 for ratio in results["ratios"].values())


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity here")
def test_default_threads_follow_the_cpu_affinity():
  """A process pinned to one core (taskset, a pytest-xdist worker) defaults to one thread,
  and so do the processes it starts."""
  script = (
    "import os, subprocess, sys\n"
    "os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
    "from tmt_dmc import utils\n"
    "child = 'from tmt_dmc import utils; print(utils.available_cores())'\n"
    "inherited = subprocess.run([sys.executable, '-c', child], capture_output=True, text=True)\n"
    "print(utils.available_cores(), inherited.stdout.strip())\n"
  )
  result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
  assert result.returncode == 0, result.stderr
  assert result.stdout.split() == ["1", "1"]
  assert utils.available_cores() == len(os.sched_getaffinity(0))
