"""TMT itself, for the comparison: the templates and the shipped transition tensor.

The tensor of a vocabulary is `storage.default_path(vocabulary)` (T+C: trot_canter.npz,
T+C+J: trot_canter_jump.npz), loaded with the templates' hash check as
`tmt_dmc.unified.make_controller` does, and driven with the quality selection.
Cost: the templates' training plus the tensor's population. The population's wall-clock
time is read from the tensor's metadata when it records it, else from the build log the
project keeps with its results (`benchmarks/results/*/build.txt`, the JSON summary
`tmt_dmc.tensor.build` prints, matched by the tensor's path).
"""

import glob
import json
import os
import re

from tmt_dmc.baselines import common
from tmt_dmc.tensor import storage
from tmt_dmc.unified import UnifiedController, UnifiedOptions

STRATEGY = "tmt"
REPOSITORY = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD_LOGS = os.path.join(REPOSITORY, "benchmarks", "results", "*", "build.txt")
# Metadata keys a tensor may carry its population time under (seconds or hours).
SECONDS_KEYS = ("population_wall_s", "wall_s", "build_wall_s")
HOURS_KEYS = ("population_wall_hours", "wall_hours")


def population_hours(tensor, path):
  """(hours, where the figure comes from) of populating `tensor`; (None, why) if unknown."""
  metadata = tensor.metadata or {}
  for key in SECONDS_KEYS:
    if key in metadata:
      return float(metadata[key]) / 3600.0, f"tensor metadata[{key!r}]"
  for key in HOURS_KEYS:
    if key in metadata:
      return float(metadata[key]), f"tensor metadata[{key!r}]"
  relative = os.path.relpath(os.path.abspath(path), REPOSITORY)
  for log in sorted(glob.glob(BUILD_LOGS)):
    with open(log, errors="replace") as file:
      text = file.read()
    for block in re.findall(r"\{[^{}]*\}", text):
      try:
        summary = json.loads(block)
      except json.JSONDecodeError:
        continue
      if summary.get("path") == relative and "wall_s_this_run" in summary:
        return float(summary["wall_s_this_run"]) / 3600.0, os.path.relpath(log, REPOSITORY)
  return None, f"no population time for {relative} in its metadata nor in {BUILD_LOGS}"


def controller(templates, vocabulary, tensor_path=None, seed=0):
  """(controller, cost) for `vocabulary`: the UnifiedController with its shipped tensor."""
  vocabulary = common.check_vocabulary(vocabulary)
  chosen = {m: templates[m] for m in vocabulary}
  path = tensor_path or storage.default_path(vocabulary)
  tensor = storage.load_for(chosen, path)
  unified = UnifiedController(chosen, tensor, UnifiedOptions(seed=seed))
  cost = common.templates_cost(templates, vocabulary)
  hours, source = population_hours(tensor, path)
  breakdown = {
    "templates_hours": cost["hours"],
    "population_hours": hours,
    "population_source": source,
    "tensor": os.path.relpath(os.path.abspath(path), REPOSITORY),
    "tensor_samples": int(tensor.filled.sum()),
  }
  return unified, {**cost, "population_hours": hours, "breakdown": breakdown}
