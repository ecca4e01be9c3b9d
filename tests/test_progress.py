"""Progress that tells the truth: stage lines, bars whose total is where the loop stops, and
the jump footprints kept on disk by the templates' hashes (planted data: no simulation)."""

import types

import numpy as np
import pytest

from tmt_dmc import progress
from tmt_dmc.tasks.planners import jump_footprint


class Clock:
  def __init__(self):
    self.now = 100.0

  def __call__(self):
    return self.now


def test_stages_print_elapsed_seconds(capsys):
  clock = Clock()
  stage = progress.Stages(clock=clock)
  stage("loading")
  clock.now += 12.34
  stage("measuring")
  out = capsys.readouterr().out.splitlines()
  assert out == ["[    0.0 s] loading", "[   12.3 s] measuring"]
  assert stage.lines == [(0.0, "loading"), (12.34, "measuring")]


def test_a_time_budget_bounds_the_total_before_the_frame_cap():
  """compare --quick: a cap of 500k frames, 36 s of budget, 512 frames a second: the bar's
  total is what 36 s give, not 500k, from the first batch on."""
  clock = Clock()
  bar = progress.BudgetBar("imitation T+C: 1 of 8", 500_000, 36.0, clock=clock, disable=True)
  assert bar.tqdm.total is None  # no rate yet: no total, rather than a wrong one
  assert "stops at 500k frames or 0:36" in bar.description
  totals = []
  for _ in range(5):
    clock.now += 1.0
    totals.append(bar.update(512))
  # After 5 s: 31 s left, less the slowest batch (1 s), so 31 more batches of 512.
  assert totals[-1] == 512 * (5 + 31)
  assert all(t < 500_000 for t in totals)
  bar.close()
  # A frame cap that binds first is the total.
  bar = progress.BudgetBar("", 4096, 3600.0, clock=clock, disable=True)
  clock.now += 1.0
  assert bar.update(512) == 4096
  # A resumed run: the frames and seconds spent before count.
  bar = progress.BudgetBar("", 10**6, 10.0, spent_frames=5120, spent_seconds=8.0, clock=clock)
  clock.now += 1.0
  assert bar.update(512) == 5120 + 512 + 512 * 1  # 1 s left after this batch, less 1 s: one more
  bar.close()


def planted_footprint(scale=1.0):
  return jump_footprint.JumpFootprint(
    takeoff=np.array([0.1, np.nan, 0.3]) * scale,
    landing=np.array([0.9, np.nan, 1.1]) * scale,
    gap_spread=np.array([0.01, np.nan, 0.02]),
    alive=np.array([1.0, 0.0, 0.95]),
    trials=np.array([5, 4, 7]),
    run_speed=1.8,
    jump_speed=2.4,
    flight=1,
    switch_speed=1.8123456789,
  )


def fake_controller(canter_hash="canter-1"):
  templates = {
    "canter": types.SimpleNamespace(content_hash=canter_hash),
    "jump": types.SimpleNamespace(content_hash="jump-1"),
  }
  return types.SimpleNamespace(
    templates=templates, tables=None, speed_tables=None, selection="quality", options=None
  )


def test_footprints_are_cached_on_disk_by_the_templates_hashes(tmp_path, monkeypatch):
  measured = []

  def measure(controller, *args, **kwargs):
    measured.append(controller.templates["canter"].content_hash)
    return planted_footprint(scale=len(measured))

  monkeypatch.setattr(jump_footprint, "measure_jump_footprint", measure)
  monkeypatch.setattr(jump_footprint, "_FOOTPRINTS", {})
  before = jump_footprint.use_cache_dir(tmp_path)
  try:
    args = ("canter", "jump", 1.8, 2.4, (0.1, 0.4))
    first = jump_footprint.footprint_of(fake_controller(), *args)
    assert len(measured) == 1 and len(list(tmp_path.glob("jump_footprint_*.npz"))) == 1
    # A new process (the in-process memo gone) reads the file back, bit for bit.
    monkeypatch.setattr(jump_footprint, "_FOOTPRINTS", {})
    again = jump_footprint.footprint_of(fake_controller(), *args)
    assert len(measured) == 1
    for name in ("takeoff", "landing", "gap_spread", "alive", "trials"):
      assert np.array_equal(getattr(first, name), getattr(again, name), equal_nan=True)
      assert getattr(first, name).dtype == getattr(again, name).dtype
    assert (again.run_speed, again.jump_speed, again.flight) == (1.8, 2.4, 1)
    assert again.switch_speed == first.switch_speed
    # A retrained template misses the cache, and so does another setting.
    retrained = jump_footprint.footprint_of(fake_controller("canter-2"), *args)
    assert measured == ["canter-1", "canter-2"]
    assert retrained.takeoff[0] == pytest.approx(0.2)
    jump_footprint.footprint_of(fake_controller(), "canter", "jump", 1.8, 2.4, (0.1, 0.4), 2)
    assert len(measured) == 3
    # A file of another key under this key's name (a collision, or a hand edit) is ignored.
    key = jump_footprint.footprint_key(fake_controller(), {"planted": True})
    path = jump_footprint.cache_path(str(tmp_path), key)
    jump_footprint.save_cached(path, planted_footprint(), {"other": True})
    assert jump_footprint.load_cached(path, key) is None
  finally:
    jump_footprint.use_cache_dir(before)


def test_without_a_cache_dir_nothing_is_written(tmp_path, monkeypatch):
  monkeypatch.setattr(jump_footprint, "measure_jump_footprint", lambda *a, **k: planted_footprint())
  monkeypatch.setattr(jump_footprint, "_FOOTPRINTS", {})
  monkeypatch.chdir(tmp_path)
  before = jump_footprint.use_cache_dir(None)
  try:
    jump_footprint.footprint_of(fake_controller(), "canter", "jump", 1.8, 2.4, (0.1, 0.4))
  finally:
    jump_footprint.use_cache_dir(before)
  assert not list(tmp_path.rglob("*.npz"))
