"""Tests for `templates.ship`: a run's checkpoint becomes a built-in's shipped template."""

import pytest
import torch

from tmt_dmc.templates import checkpoint, ship
from tmt_dmc.templates import controller as template_controller


@pytest.fixture(scope="module")
def run_payload():
  """The shipped trot as a run left it: training state, an embedded clip, a run's name."""
  payload = checkpoint.load(checkpoint.shipped_path("trot"))
  return {
    **payload,
    "config": {**payload["config"], "motion": "trot_run"},
    "optimizer": {"state": {}},
    "torch_rng": torch.get_rng_state(),
    "motion_clip": {"name": "trot_run"},
  }


def test_a_run_ships_under_the_built_in_s_name_without_its_training_state(run_payload, tmp_path):
  shipped = ship.as_builtin(run_payload, "trot", "runs/trot_run/checkpoint.pt")
  assert shipped["config"]["motion"] == "trot"
  assert not set(ship.TRAINING_ONLY) & set(shipped)
  assert shipped["metadata"]["shipped_from"] == "runs/trot_run/checkpoint.pt"
  checkpoint.save(tmp_path / "trot.pt", shipped)
  loaded = template_controller.load(str(tmp_path / "trot.pt"))
  assert loaded.name == "trot"
  assert loaded.content_hash == checkpoint.content_hash(run_payload)


def test_a_run_on_another_reference_or_character_does_not_ship(run_payload):
  with pytest.raises(ValueError, match=r"hashing to \w+; the installed 'canter' hashes to"):
    ship.as_builtin(run_payload, "canter", "run.pt")
  biped = {**run_payload, "metadata": {**run_payload["metadata"], "character": "biped"}}
  with pytest.raises(ValueError, match=r"a template of the 'biped' character; 'trot' is"):
    ship.as_builtin(biped, "trot", "run.pt")
  with pytest.raises(ValueError, match=r"'bound' is not a built-in"):
    ship.as_builtin(run_payload, "bound", "run.pt")


def test_a_built_in_without_a_shipped_template_names_the_command_that_trains_one(
  monkeypatch, tmp_path
):
  monkeypatch.setattr(checkpoint, "SHIPPED_DIR", str(tmp_path))
  with pytest.raises(FileNotFoundError, match=r"no shipped template for 'walk' at .*walk\.pt"):
    template_controller.load("walk")
