"""One saved unified controller: round trip bit for bit, no pickle, changed templates refused."""

import io
import json
import zipfile

import numpy as np
import pytest
from absl import app

from tmt_dmc import artifact
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor.quality import Preferences
from tmt_dmc.unified import UnifiedController, UnifiedOptions, make_controller

VOCABULARY = ("trot", "canter", "jump")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
  controller = make_controller(
    VOCABULARY,
    speed_ramp=1.0,
    preferences=Preferences(duration=0.5),
    route_reliability={("trot", "jump"): 0.75},
  )
  path = tmp_path_factory.mktemp("artifact") / "controller.tmtc"
  controller.save(path)
  return controller, path


def drive(controller):
  """The actions and switches of 30 steps of 3 worlds with requests."""
  worlds = SwitchingWorlds(VOCABULARY, 3, seed=4)
  worlds.reset_to_reference(range(3), 0, 0.3)
  controller.clear_requests()
  controller.request(worlds, [0, 1], "canter", directive=[2.0, 0.0])
  controller.request(worlds, [2], "jump", directive=[1.5, 0.0])
  actions = []
  for _ in range(30):
    actions.append(controller.act(worlds))
    worlds.step(actions[-1])
  worlds.close()
  return np.array(actions), [switch[1:] for switch in controller.switches[-3:]]


def test_round_trip_bit_for_bit(saved):
  controller, path = saved
  loaded = UnifiedController.load(path)
  assert loaded.options == controller.options
  assert list(loaded.templates) == list(VOCABULARY)
  for name in VOCABULARY:
    assert loaded.templates[name].content_hash == controller.templates[name].content_hash
  np.testing.assert_array_equal(loaded.tables.table("quality"), controller.tables.table("quality"))
  expected, expected_switches = drive(controller)
  actions, switches = drive(loaded)
  assert len(switches) == 3 and switches == expected_switches
  np.testing.assert_array_equal(actions, expected)


def test_the_file_is_json_and_numpy_not_pickle(saved):
  _, path = saved
  with zipfile.ZipFile(path) as archive:
    names = set(archive.namelist())
    header = json.loads(archive.read("header.json"))
    for name in names - {"header.json"}:
      with np.load(io.BytesIO(archive.read(name)), allow_pickle=False) as arrays:
        assert all(arrays[key].dtype != object for key in arrays.files)
  assert names == {"header.json", "tensor.npz", *(f"templates/{m}.npz" for m in VOCABULARY)}
  assert header["format"] == artifact.FORMAT and header["vocabulary"] == list(VOCABULARY)


def rewrite(path, target, name, update_header):
  """A copy of the archive at `path` with one weight of `name`'s template changed."""
  with zipfile.ZipFile(path) as archive:
    members = {member: archive.read(member) for member in archive.namelist()}
  member = f"templates/{name}.npz"
  with np.load(io.BytesIO(members[member])) as arrays:
    changed = {key: arrays[key].copy() for key in arrays.files}
  changed["actor:module.0.module.0.body.4.bias"][0] += 1e-3
  buffer = io.BytesIO()
  np.savez_compressed(buffer, **changed)
  members[member] = buffer.getvalue()
  if update_header:  # as if the header's hash were rewritten too: the weights' hash remains
    header = json.loads(members["header.json"])
    header["templates"][name]["sha256"] = artifact._sha256(members[member])
    members["header.json"] = json.dumps(header)
  with zipfile.ZipFile(target, "w") as archive:
    for key, data in members.items():
      archive.writestr(key, data)


@pytest.mark.parametrize("update_header", [False, True])
def test_a_changed_template_is_refused_by_name(saved, tmp_path, update_header):
  _, path = saved
  target = tmp_path / "changed.tmtc"
  rewrite(path, target, "canter", update_header)
  with pytest.raises(ValueError, match="the template 'canter' was changed"):
    UnifiedController.load(target)


def test_not_a_saved_controller(tmp_path):
  bad = tmp_path / "bad.tmtc"
  bad.write_bytes(b"not a zip")
  with pytest.raises(ValueError, match="not a saved controller"):
    UnifiedController.load(bad)
  with pytest.raises(FileNotFoundError, match="no saved controller"):
    UnifiedController.load(tmp_path / "absent.tmtc")


def test_the_flag_names_missing_motions(saved):
  _, path = saved
  assert list(artifact.load_from_flag(str(path), ("trot", "jump")).templates) == list(VOCABULARY)
  with pytest.raises(app.UsageError, match=r"--controller=.*lack \['pace'\]"):
    artifact.load_from_flag(str(path), ("trot", "pace"))


def test_options_saved_before_the_value_timing_keep_switching_at_once():
  old = artifact._options_from_json({"selection": "value", "max_wait_s": 2.0}, "old.zip")
  assert old.value_ratio == 0.0 and old.alpha == "mean" and old.alive_threshold is None
  saved = artifact._options_from_json(artifact._options_json(UnifiedOptions()), "new.zip")
  assert saved == UnifiedOptions() and saved.value_ratio == 1.0


def test_a_run_s_checkpoint_as_a_template_saves_without_its_resume_state(tmp_path):
  import torch

  from tmt_dmc.templates import checkpoint
  from tmt_dmc.templates.controller import TemplateController

  controller = make_controller(("trot", "canter"))
  # The trot as a training run's checkpoint holds it: optimizer and random state besides.
  payload = checkpoint.load(checkpoint.shipped_path("trot"))
  payload.update(optimizer={"state": {0: {"exp_avg": torch.ones(3)}}}, torch_rng=torch.ones(5))
  payload["iteration"] = 12
  controller.templates["trot"] = TemplateController(payload)
  path = tmp_path / "from_a_run.tmtc"
  controller.save(path)
  loaded = UnifiedController.load(path)
  assert loaded.templates["trot"].content_hash == controller.templates["trot"].content_hash
  with zipfile.ZipFile(path) as archive:
    header = json.loads(archive.read("header.json"))
  assert not {"optimizer", "torch_rng", "iteration"} & set(header["templates"]["trot"]["extra"])
