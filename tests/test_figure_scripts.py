"""The figure scripts that `benchmarks/rerun_figures.sh` runs and no other test covers:
`benchmarks.templates`, `benchmarks.plot_tensor` and `benchmarks.jump_plans`, each run as a
program (they define their flags on import) on the shipped files, in tiny settings."""

import ast
import json
import os
import re
import subprocess
import sys

import numpy as np

from tmt_dmc.tensor import storage
from tmt_dmc.tensor.quality import quality

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def run(*args):
  env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
  completed = subprocess.run(
    [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
  )
  assert completed.returncode == 0, completed.stderr[-3000:]
  return completed.stdout


def test_templates_summary_reproduces_the_shipped_table_rows(tmp_path):
  out = tmp_path / "summary.json"
  run(
    "-m",
    "benchmarks.templates",
    "--templates=trot,stand",
    f"--from_results={os.path.join(RESULTS, 'templates')}",
    f"--json_out={out}",
  )
  rows = json.loads(out.read_text())["templates"]
  shipped = json.load(open(os.path.join(RESULTS, "templates", "trot.json")))
  assert rows["trot"]["alive_rate"] == shipped["alive_rate"]
  assert rows["stand"]["speed_error"] is None  # stand has no speed to track
  table = (tmp_path / "summary.md").read_text().splitlines()
  committed = open(os.path.join(RESULTS, "templates", "summary.md")).read().splitlines()
  for motion in ("trot", "stand"):
    (ours,) = [line for line in table if line.startswith(f"| {motion} |")]
    assert ours in committed


def test_plot_tensor_marks_the_argmax_of_q(tmp_path):
  output = run(
    "-m", "benchmarks.plot_tensor", "--vocab=trot,canter", "--pair=trot:canter", f"--out={tmp_path}"
  )
  assert (tmp_path / "trot_canter.png").stat().st_size > 0
  assert (tmp_path / "all_pairs.png").stat().st_size > 0
  tables = quality(storage.load(storage.default_path(("trot", "canter"))))
  slice_ = tables.quality[tables.index("trot"), :, tables.index("canter"), :]
  best = np.unravel_index(np.argmax(slice_), slice_.shape)
  chosen = ast.literal_eval(re.search(r"trot_canter\.png: (.*)", output).group(1))
  assert chosen["source_phase"] == best[0] / tables.source_cells
  assert chosen["destination_phase"] == best[1] / tables.destination_cells
  assert chosen["quality"] == slice_.max()


def test_jump_plans_reports_every_plan_and_plots_it(tmp_path):
  # The planner measures each plan's footprints with 512 worlds a speed; 16 keep it short.
  program = (
    "import functools, sys\n"
    "from absl import app\n"
    "from tmt_dmc.tasks.planners import hole_jump\n"
    "hole_jump.footprint_of = functools.partial(hole_jump.footprint_of, worlds=16)\n"
    "from benchmarks import jump_plans\n"
    "sys.argv = ['jump_plans'] + sys.argv[1:]\n"
    "app.run(jump_plans.main)\n"
  )
  out, plot = tmp_path / "plans.json", tmp_path / "plans.png"
  run("-c", program, f"--json_out={out}", f"--plot_out={plot}", "--hole_widths=0.4", "--cache_dir=")
  result = json.loads(out.read_text())
  assert len(result["plans"]) >= 2
  for row in result["plans"]:
    assert len(row["footprints"]) == 3  # the canter's low, nominal and top speeds
    widest_gap = max(f["widest_gap_m"] for f in row["footprints"] if f["widest_gap_m"] is not None)
    assert abs(row["widest_clearable_hole_m"] - (widest_gap - result["allowance_m"])) < 2e-3
  assert set(result["plan_per_hole"]) == {"0.4"}
  assert plot.stat().st_size > 0
