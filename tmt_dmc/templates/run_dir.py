"""A training run's folder: what the training commands do with an earlier run in it."""

import glob
import os
import shutil

from tmt_dmc import utils
from tmt_dmc.templates import checkpoint


def prepare(run_dir, logs_name, resume, overwrite, error=ValueError):
  """Refuses to train over an earlier run in `run_dir` unless `resume` (continue it) or
  `overwrite` (replace it) says what to do, raising `error` naming the flags; a resumed
  run's CSV logs (under `run_dir/logs_name`) lose the rows logged after its checkpoint (a
  kill between checkpoints), which it is about to log again."""
  if resume and overwrite:
    raise error("--resume continues the run in --run_dir, --overwrite replaces it: not both")
  saved = os.path.join(run_dir, "checkpoint.pt")
  logs = os.path.join(run_dir, logs_name)
  if resume:
    if os.path.exists(saved):
      try:
        samples = checkpoint.load(saved)["metadata"]["samples"]
      except (ValueError, KeyError) as problem:
        raise error(f"--resume: {problem}") from problem
      trim_logs(logs, samples)
    return
  earlier = [path for path in (saved, logs) if os.path.exists(path)]
  if earlier and not overwrite:
    raise error(
      f"--run_dir={run_dir} already holds a run ({', '.join(earlier)}): continue it with "
      "--resume, start a fresh one with another --run_dir, or replace it with --overwrite"
    )
  if os.path.exists(saved):
    os.remove(saved)
  shutil.rmtree(logs, ignore_errors=True)


def trim_logs(logs, samples):
  """Drops the CSV rows of steps after `samples` (and any torn last line) under `logs`."""

  def kept(line):
    try:
      return float(line.split(",", 1)[0]) <= samples and line.endswith("\n")
    except ValueError:
      return False

  for path in glob.glob(os.path.join(logs, "scalars", "*.csv")):
    with open(path) as file:
      lines = file.readlines()
    rows = [line for line in lines if kept(line)]
    if len(rows) != len(lines):
      with utils.atomic_write(path, "w") as file:
        file.writelines(rows)
