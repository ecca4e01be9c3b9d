"""Characters are values: a second (toy) character passes through motions and the engine."""

import dataclasses
import pathlib
import re

import numpy as np
import pytest
import torch

from tmt_dmc import characters, motions
from tmt_dmc.characters import legs
from tmt_dmc.sim import BatchedQuadrupedEnv
from tmt_dmc.sim.physics import ModelIndex, build_model
from tmt_dmc.walkers import quadruped

ROOT = pathlib.Path(__file__).resolve().parents[1]
LONG_THIGH, LONG_CALF = 0.26, 0.26


class LongLeggedQuadruped(quadruped.Quadruped):
  """The dog with longer thighs and calves: a toy second walker."""

  def _build(self, name="walker", **kwargs):
    super()._build(name=name, **kwargs)
    root = self.mjcf_model
    for leg in quadruped.LEGS:
      root.find("body", f"{leg}_calf").pos = (0.0, 0.0, -LONG_THIGH)
    for cls in ("foot",):
      default = root.find("default", cls)
      default.geom.pos = (0.0, 0.0, -LONG_CALF)
      default.site.pos = (0.0, 0.0, -LONG_CALF)


def _long_legged():
  dog = characters.get("quadruped")
  limbs = dataclasses.replace(dog.limbs, thigh_length=LONG_THIGH, calf_length=LONG_CALF)
  stand = dog.nominal_pose()[:3]
  height = dog.foot_radius - limbs.leg_fk("front_left", stand)[2]
  return dataclasses.replace(
    dog,
    name="long_legged_test",
    walker_factory=LongLeggedQuadruped,
    limbs=limbs,
    standing_height=float(height),
  )


@pytest.fixture(scope="module")
def long_legged():
  character = characters.register(_long_legged(), overwrite=True)
  params = dataclasses.replace(
    motions.parameters("trot"), name="long_trot", character=character.name, body_height=0.34
  )
  motions.register("long_trot", lambda: motions.Gait(params).motion(120), overwrite=True)
  yield character
  motions.unregister("long_trot")


def test_the_quadruped_is_a_registered_character():
  dog = characters.get("quadruped")
  assert dog is characters.QUADRUPED
  assert dog.num_joints == 12 and dog.num_feet == 4
  assert "quadruped" in characters.names()
  with pytest.raises(ValueError, match="unknown character 'robot'.*quadruped"):
    characters.get("robot")


def test_a_character_refuses_mismatched_fields():
  dog = characters.get("quadruped")
  with pytest.raises(ValueError, match="nominal_joints has 3 angles for 12 joints"):
    dataclasses.replace(dog, nominal_joints=(0.0, 0.9, -1.8))
  with pytest.raises(ValueError, match="foot_geoms needs one entry per foot"):
    dataclasses.replace(dog, foot_geoms=("front_left_foot",))


def test_registering_another_character_under_a_taken_name_is_refused():
  with pytest.raises(ValueError, match="registered already"):
    characters.register(dataclasses.replace(characters.get("quadruped")))


def test_long_legs_kinematics_match_the_compiled_model(long_legged):
  physics, walker, _ = build_model(character=long_legged)
  index = ModelIndex.from_physics(physics, walker, long_legged)
  angles = np.tile([0.1, 0.7, -1.4], 4)
  physics.data.qpos[index.joint_qpos] = angles
  physics.data.qpos[index.root_qpos] = (0, 0, 1.0, 1, 0, 0, 0)
  physics.forward()
  feet = physics.bind([walker.mjcf_model.find("geom", g) for g in long_legged.foot_geoms]).xpos
  torso = physics.bind(walker.root_body).xpos
  np.testing.assert_allclose(long_legged.limbs.forward_kinematics(angles) + torso, feet, atol=1e-9)
  # The dog's own geometry would put its feet elsewhere: the character is what counts.
  assert not np.allclose(characters.QUADRUPED.limbs.forward_kinematics(angles) + torso, feet)


def test_long_legged_motion_tables_validate(long_legged):
  motion = motions.get("long_trot")
  assert motion.character == "long_legged_test"
  phase = np.linspace(0.0, 1.0, 50, endpoint=False)
  feet = long_legged.limbs.forward_kinematics(motion.joint_angles(phase))
  # The IK used the long legs: their FK puts the stance feet on the ground.
  height = motion.root_height(phase)[:, None] + feet[..., 2]
  stance = motion.foot_contacts(phase)
  np.testing.assert_allclose(height[stance], long_legged.foot_radius, atol=0.01)
  # The dog's legs at the same angles would not reach the ground: the tables are the long legs'.
  dog_feet = characters.QUADRUPED.limbs.forward_kinematics(motion.joint_angles(phase))
  dog_height = motion.root_height(phase)[:, None] + dog_feet[..., 2]
  assert np.all(dog_height[stance] > long_legged.foot_radius + 0.03)


def test_long_legged_character_steps_in_the_batched_engine(long_legged):
  env = BatchedQuadrupedEnv(num_worlds=4, motion="long_trot", seed=0)
  assert env.character is long_legged
  td = env.reset()
  assert td["observation"].shape == (4, env.observation_spec["observation"].shape[-1])
  heights = []
  for _ in range(10):
    td["action"] = torch.zeros(4, 12)
    td = env.step(td)["next"]
    heights.append(env.physics.qpos[:, 2].copy())
  assert np.all(np.isfinite(td["observation"].numpy()))
  # Started from the long-legged reference: the torso rides higher than the dog's legs reach
  # in a trot (0.28 m), and the PD targets of the reference hold it up for a while.
  assert np.mean(heights[0]) > 0.32
  assert np.mean(heights[-1]) > 0.29
  assert env.fall_count == 0
  env.close()


def test_three_joint_legs_refuse_a_mismatched_geometry():
  with pytest.raises(ValueError, match="one .x, y, z. per leg"):
    legs.ThreeJointLegs(("left", "right"), ((0, 0, 0),), 0.1, 0.3, 0.3)


# Files that belong to the quadruped character and may read its walker module's constants.
QUADRUPED_FILES = {
  "tmt_dmc/walkers/quadruped.py",
  "tmt_dmc/walkers/__init__.py",
  "tmt_dmc/characters/quadruped.py",
}
CONSTANT_IMPORT = re.compile(
  r"from tmt_dmc\.walkers\.quadruped import|from tmt_dmc\.walkers import quadruped|"
  r"import tmt_dmc\.walkers\.quadruped"
)


def test_no_module_outside_the_quadruped_character_imports_its_constants():
  offenders = []
  for folder in ("tmt_dmc", "benchmarks"):
    for path in sorted((ROOT / folder).rglob("*.py")):
      relative = path.relative_to(ROOT).as_posix()
      if relative in QUADRUPED_FILES:
        continue
      if CONSTANT_IMPORT.search(path.read_text()):
        offenders.append(relative)
  assert offenders == [], f"these modules import the quadruped's constants: {offenders}"


def test_a_tensor_of_another_character_is_refused(tmp_path, long_legged):
  from tmt_dmc import templates
  from tmt_dmc.tensor import storage

  loaded = templates.load_all(("trot", "canter"))
  tensor = storage.load_for(loaded)
  assert tensor.metadata.get("character", "quadruped") == "quadruped"
  tensor.metadata["character"] = long_legged.name
  path = tmp_path / "other.npz"
  storage.save(tensor, path)
  with pytest.raises(ValueError, match="is for character 'long_legged_test', not 'quadruped'"):
    storage.load_for(loaded, path)


def test_a_checkpoint_of_another_character_is_refused(long_legged):
  from tmt_dmc.templates import checkpoint
  from tmt_dmc.templates.controller import TemplateController

  payload = checkpoint.load(checkpoint.shipped_path("stand"))
  payload["metadata"] = {**payload["metadata"], "character": long_legged.name}
  with pytest.raises(ValueError, match="is for character 'long_legged_test', not 'quadruped'"):
    TemplateController(payload, where="stand.pt")
