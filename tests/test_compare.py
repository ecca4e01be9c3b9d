"""Tests for `python -m benchmarks.compare`: outputs, traceability, costs, bad input."""

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from benchmarks import compare
from tmt_dmc import templates
from tmt_dmc.baselines import tmt

TINY_FLAGS = [
  "--quick",
  "--trials=2",
  "--budget_hours=0.0002",
  "--num_worlds=12",
  "--train_worlds=8",
  "--steps_per_batch=8",
  "--minibatch=64",
  "--hidden=16,16",
  "--steady_worlds=4",
  "--settle_s=1.0",
  "--hold_s=1.0",
  "--noprogress",
  "--seed=3",
]


def run_cli(*flags):
  env = dict(os.environ, OMP_NUM_THREADS="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "osmesa"))
  return subprocess.run(
    [sys.executable, "-m", "benchmarks.compare", *flags],
    env=env,
    capture_output=True,
    text=True,
    timeout=300,
    cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
  )


def test_quick_run_writes_a_traceable_table(tmp_path):
  out = tmp_path / "compare"
  result = run_cli(*TINY_FLAGS, f"--out={out}")
  assert result.returncode == 0, result.stderr[-3000:]
  for name in ("compare.json", "compare.md", "compare.png"):
    assert (out / name).stat().st_size > 0, name
  assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  table = json.loads((out / "compare.json").read_text())
  assert table["complete"] and table["settings"]["trials"] == 2
  assert (table["settings"]["settle_s"], table["settings"]["hold_s"]) == (1.0, 1.0)
  commit = table["settings"]["commit"]
  assert commit and commit != "unknown"
  tc, tcj = "trot+canter", "trot+canter+jump"
  assert set(table["results"]) == {"imitation", "gating", "value_function", "tmt"}
  for strategy, steps in table["results"].items():
    assert set(steps[tc]["pairs"]) == {"trot:canter", "canter:trot"}
    assert len(steps[tcj]["pairs"]) == 6
    for step in steps.values():
      for cell in step["pairs"].values():
        assert cell["seed"] == 3 and cell["commit"] == commit
        assert cell["trials_requested"] == 2 and cell["trials"] + cell["invalid"] == 2
        trained = strategy in ("imitation", "gating")
        assert cell["budget_hours"] == (0.0002 if trained else None)
        assert (cell["run"] is not None) == trained
        if trained:
          assert os.path.exists(os.path.join(cell["run"], "checkpoint.pt"))
  assert table["results"]["tmt"][tcj]["pairs"]["jump:canter"]["paper"] == 0.91
  assert table["results"]["imitation"][tc]["paper_hours"] == 155.96
  # Costs are cumulative: every training run so far, templates where used, populations.
  hours = {m: templates.load(m).metadata["wall_hours"] for m in ("trot", "canter", "jump")}
  results = table["results"]
  imitation = [results["imitation"][k]["trained"]["wall_hours"] for k in (tc, tcj)]
  assert results["imitation"][tcj]["hours"] == pytest.approx(sum(imitation))
  gate = [results["gating"][k]["trained"]["wall_hours"] for k in (tc, tcj)]
  assert results["gating"][tcj]["hours"] == pytest.approx(sum(hours.values()) + sum(gate))
  assert results["value_function"][tc]["hours"] == pytest.approx(hours["trot"] + hours["canter"])
  loaded = {m: templates.load(m) for m in hours}
  population = [tmt.controller(loaded, k.split("+"))[1]["population_hours"] for k in (tc, tcj)]
  assert results["tmt"][tc]["hours"] == pytest.approx(
    hours["trot"] + hours["canter"] + population[0]
  )
  assert results["tmt"][tcj]["hours"] == pytest.approx(sum(hours.values()) + sum(population))
  # Forgetting: T:C and C:T of every strategy, before and after the jump joined.
  rows = {(r["strategy"], r["pair"]): r for r in table["forgetting"]}
  assert len(rows) == 8
  row = rows[("gating", "canter:trot")]
  assert row["added"] == ["jump"]
  assert row["before"] == results["gating"][tc]["pairs"]["canter:trot"]["success_rate"]
  assert row["after"] == results["gating"][tcj]["pairs"]["canter:trot"]["success_rate"]
  text = (out / "compare.md").read_text()
  assert "| TMT | T+C+J |" in text and "(155.96)" in text and "Forgetting" in text


def test_the_figure_tells_a_zero_bar_from_a_missing_one(tmp_path):
  """Redrawn from the committed compare.json, with one cell planted missing."""
  committed = os.path.join(os.path.dirname(compare.__file__), "results", "compare", "compare.json")
  result = json.loads(open(committed).read())
  result["results"]["gating"]["trot+canter+jump"]["pairs"]["jump:trot"]["success_rate"] = None
  planted = tmp_path / "compare.json"
  planted.write_text(json.dumps(result))
  path, notes = compare.replot(str(planted))
  assert path == str(tmp_path / "compare.png") and os.path.getsize(path) > 0
  assert ("gating", "trot+canter+jump", "jump:trot", "n/a") in notes
  # Motion Imitation's T->J and C->J: measured, none succeeded.
  zeros = {(s, pair) for s, _, pair, note in notes if note == "0.00"}
  assert zeros == {("imitation", "trot:jump"), ("imitation", "canter:jump")}


def test_bad_input_is_a_clear_error(tmp_path):
  with pytest.raises(ValueError, match="unknown strategies"):
    compare.parse_strategies(["tmt", "dagger"])
  with pytest.raises(ValueError, match="twice"):
    compare.parse_strategies(["tmt", "tmt"])
  with pytest.raises(ValueError, match="unknown motions.*gallop"):
    compare.parse_schedule(["trot+canter", "trot+canter+gallop"])
  with pytest.raises(ValueError, match="must grow"):
    compare.parse_schedule(["trot+canter+jump", "trot+canter"])
  with pytest.raises(ValueError, match="must grow"):
    compare.parse_schedule(["trot+canter", "canter+trot"])
  with pytest.raises(ValueError, match="two or more"):
    compare.parse_schedule(["trot"])
  assert compare.parse_schedule(["trot+canter", "trot+canter+jump"])[1] == (
    "trot",
    "canter",
    "jump",
  )
  # TMT without a tensor for a step fails before anything is trained.
  settings = compare.Settings(
    strategies=("imitation", "tmt"), schedule=("trot+stand",), out=str(tmp_path)
  )
  with pytest.raises(ValueError, match=r"hold_s must be"):
    compare.check_settings(dataclasses.replace(settings, hold_s=0.0))
  with pytest.raises(FileNotFoundError, match="tensor.build --vocab=trot,stand"):
    compare.run(settings)
  assert not (tmp_path / "runs").exists()
  # The command line's refusal: test_failure_behaviour's table, in its process.


def test_a_held_out_evaluation_seed_keeps_the_training_and_writes_beside_it(tmp_path):
  same = compare.Settings(seed=0, out=str(tmp_path))
  held_out = compare.Settings(seed=0, eval_seed=7001, out=str(tmp_path))
  assert compare.evaluation_seed(same) == 0 and compare.evaluation_seed(held_out) == 7001
  assert compare.output_name(same, "json") == "compare.json"
  assert compare.output_name(held_out, "md") == "compare_seed7001.md"
  # Training settings (what a checkpoint is reused by) do not see the evaluation seed.
  assert compare._training_overrides(held_out) == compare._training_overrides(same)
  assert "evaluation seed 7001 (trained on seed 0)" in compare._seed_text(held_out)
  with pytest.raises(ValueError, match="eval_seed"):
    compare.check_settings(compare.Settings(eval_seed=-1, out=str(tmp_path)))
