"""Tests for `python -m benchmarks.budget_curve`: snapshots of one run, the curve's rows."""

import json

import numpy as np
import pytest
import torch

from benchmarks import budget_curve, compare
from tmt_dmc.baselines import common
from tmt_dmc.templates import checkpoint

# Each step's budget, standing in for the templates' 5.7e7 samples (8 worlds x 8 steps a batch).
BUDGET = 256


def tiny_settings(tmp_path, **changes):
  settings = compare.Settings(
    strategies=("imitation", "gating"),
    schedule=(("trot", "canter"),),
    trials=2,
    seed=3,
    budget_hours=1.0,
    budget_of_templates=True,
    out=str(tmp_path / "out"),
    runs_dir=str(tmp_path / "runs"),
    snapshots=(64, 192),
    num_worlds=12,
    train_worlds=8,
    steps_per_batch=8,
    minibatch=64,
    hidden=(16, 16),
    steady_worlds=4,
    threads=1,
    progress=False,
    settle_s=1.0,
    hold_s=1.0,
  )
  return compare.Settings(**{**settings.__dict__, **changes})


@pytest.fixture
def small_budget(monkeypatch):
  monkeypatch.setattr(common, "templates_cost", lambda loaded, vocabulary: {"samples": BUDGET})


def test_one_run_keeps_its_snapshots_and_every_point_is_evaluated_once(
  tmp_path, small_budget, monkeypatch
):
  settings = tiny_settings(tmp_path)
  curve = budget_curve.run(settings)
  for strategy in ("imitation", "gating"):
    run_dir = compare.run_folder(settings, strategy, ("trot", "canter"))
    snapshots = {p: checkpoint.load(f"{run_dir}/snapshot_{p}.pt") for p in (64, 192)}
    final = checkpoint.load(f"{run_dir}/checkpoint.pt")
    assert [s["metadata"]["samples"] for s in snapshots.values()] == [64, 192]
    assert final["metadata"]["samples"] == BUDGET
    # One run: the learning goes on past each snapshot.
    weights = [torch.cat([v.flatten() for v in s["actor"].values()]) for s in snapshots.values()]
    assert not torch.equal(weights[0], weights[1])
    rows = curve["points"][strategy]["trot+canter"]
    assert sorted(rows, key=int) == ["64", "192", str(BUDGET)]
    for row in rows.values():
      assert set(row["pairs"]) == {"trot:canter", "canter:trot"}
      rates = [c["success_rate"] for c in row["pairs"].values() if c["success_rate"] is not None]
      assert row["mean_success"] == (pytest.approx(np.mean(rates)) if rates else None)
      assert {c["trials"] + c["invalid"] for c in row["pairs"].values()} == {2}
  saved = json.loads((tmp_path / "out" / "budget_curve.json").read_text())
  assert saved["points"] == curve["points"]
  text = (tmp_path / "out" / "budget_curve.md").read_text()
  assert "| Motion Imitation | T+C | 64 |" in text and "| Gating Network | T+C | 256 |" in text
  assert (tmp_path / "out" / "budget_curve.png").read_bytes()[:4] == b"\x89PNG"

  # A rerun evaluates nothing it already has, and trains nothing more.
  def evaluated_again(*args):
    raise AssertionError("a point was evaluated twice")

  monkeypatch.setattr(budget_curve, "evaluate_point", evaluated_again)
  assert budget_curve.run(settings)["points"] == curve["points"]


def test_an_unfinished_run_gives_only_its_snapshots(tmp_path, small_budget):
  settings = tiny_settings(tmp_path, strategies=("imitation",), budget_hours=1e-9)
  loaded = {m: None for m in ("trot", "canter")}
  compare._train("imitation", ("trot", "canter"), loaded, settings)
  # The hour budget stopped it after one batch: its snapshot at 64 samples is a point of
  # the curve; its last weights, short of the budget, are not.
  points = budget_curve.checkpoints_of(settings, loaded, "imitation", ("trot", "canter"))
  run_dir = compare.run_folder(settings, "imitation", ("trot", "canter"))
  assert checkpoint.load(f"{run_dir}/checkpoint.pt")["metadata"]["samples"] == 64
  assert points == [(64, f"{run_dir}/snapshot_64.pt")]


def test_a_budget_given_twice_is_refused(tmp_path):
  with pytest.raises(ValueError, match="leave budget_frames out"):
    compare.check_settings(tiny_settings(tmp_path, budget_frames=1000))
  with pytest.raises(ValueError, match="snapshots"):
    compare.check_settings(tiny_settings(tmp_path, snapshots=(0,)))


def test_rows_of_other_templates_are_dropped(tmp_path):
  settings = tiny_settings(tmp_path)
  path = tmp_path / "budget_curve.json"
  hashes = {"trot": "a", "canter": "b"}
  kept = {"seed": 3, "trials": 2, "templates": hashes, "points": {"imitation": {"x": {}}}}
  path.write_text(json.dumps(kept))
  assert budget_curve._load_curve(str(path), settings, hashes) == kept
  # A retrained canter: its steady state, and so every row's success test, changed.
  fresh = budget_curve._load_curve(str(path), settings, {**hashes, "canter": "c"})
  assert fresh["points"] == {} and fresh["templates"]["canter"] == "c"


def test_a_run_trained_towards_another_budget_is_refused(tmp_path, monkeypatch):
  settings = tiny_settings(tmp_path, strategies=("imitation",))
  loaded = {m: None for m in ("trot", "canter")}
  monkeypatch.setattr(common, "templates_cost", lambda loaded, vocabulary: {"samples": 64})
  compare._train("imitation", ("trot", "canter"), loaded, settings)
  run_dir = compare.run_folder(settings, "imitation", ("trot", "canter"))
  assert checkpoint.load(f"{run_dir}/checkpoint.pt")["metadata"]["budget_samples"] == 64
  # The templates retrained: the step's budget grows, and the run's annealing was another's.
  monkeypatch.setattr(common, "templates_cost", lambda loaded, vocabulary: {"samples": 128})
  with pytest.raises(ValueError, match="trained towards 64 samples.*budget is 128"):
    compare._train("imitation", ("trot", "canter"), loaded, settings)
