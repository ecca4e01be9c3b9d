"""Typed settings: flags derived from dataclasses, and checkpoints' configs read back."""

import dataclasses
import typing

import pytest
from absl import flags

from tmt_dmc import config as settings
from tmt_dmc.sim import EnvConfig
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates.config import PPOConfig, RunConfig
from tmt_dmc.tensor.population import PopulationConfig
from tmt_dmc.unified import UnifiedOptions

CLASSES = (PPOConfig, RunConfig, EnvConfig, PopulationConfig, UnifiedOptions)


@dataclasses.dataclass(frozen=True)
class Inner:
  rate: float = 0.5
  """A rate."""


@dataclasses.dataclass(frozen=True)
class Toy:
  count: int = 3
  """How many."""
  name: str | None = None
  """A name."""
  fast: bool = False
  """Go fast."""
  mode: typing.Literal["a", "b"] = "a"
  """The mode."""
  words: tuple[str, ...] = ("x", "y")
  """Some words."""
  sizes: tuple[int, ...] | None = None
  """Some sizes."""
  inner: Inner = dataclasses.field(default_factory=lambda: Inner(rate=0.25))
  """Nested."""
  workers: int | None = dataclasses.field(default=None, metadata={"flag": "threads"})
  """Renamed on the command line."""
  data: dict | None = dataclasses.field(default=None, metadata={"flag": None})
  """No flag: data."""


def parsed(cls, argv, **define):
  values = flags.FlagValues()
  settings.define_flags(cls, flag_values=values, **define)
  values(["program", *argv])
  return values


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_setting_is_documented_and_becomes_a_flag(cls):
  leaves = settings.settings(cls)
  assert all(leaf.doc for leaf in leaves)
  values = parsed(cls, [])
  for leaf in leaves:
    if leaf.flag is not None:
      assert values[leaf.flag].help.endswith(leaf.doc), leaf.name  # an enum's has its choices first
  assert settings.from_flags(cls, values) == cls()


def test_flags_round_trip_through_a_settings_class():
  values = parsed(Toy, [])
  assert settings.from_flags(Toy, values) == Toy()
  assert values["rate"].default == 0.25  # the outer class's default for its nested one
  assert values["mode"].parser.enum_values == ["a", "b"] and values["words"].default == ["x", "y"]
  assert (
    "data" not in values
    and "workers" not in values
    and values["threads"].help == "Renamed on the command line."
  )
  argv = ["--count=7", "--name=n", "--fast", "--mode=b", "--words=p,q,r", "--sizes=8,16"]
  values = parsed(Toy, [*argv, "--rate=0.75", "--threads=2"])
  toy = settings.from_flags(Toy, values, data={"k": 1})
  assert toy == Toy(7, "n", True, "b", ("p", "q", "r"), (8, 16), Inner(0.75), 2, {"k": 1})
  with pytest.raises(flags.IllegalFlagValueError):
    parsed(Toy, ["--mode=c"])
  with pytest.raises(flags.IllegalFlagValueError, match="int"):
    settings.from_flags(Toy, parsed(Toy, ["--sizes=8,big"]))
  # A program that defines a flag itself: excluded, and read back all the same.
  values = parsed(Toy, [], exclude=("count",))
  assert "count" not in values
  flags.DEFINE_integer("count", 9, "By hand.", flag_values=values)
  values(["program"])
  assert settings.from_flags(Toy, values).count == 9
  with pytest.raises(ValueError, match="no fields"):
    parsed(Toy, [], exclude=("cuont",))


def test_undocumented_or_unflaggable_fields_are_refused():
  @dataclasses.dataclass
  class Bare:
    size: int = 1

  with pytest.raises(TypeError, match="Bare.size has no docstring"):
    settings.settings(Bare)

  @dataclasses.dataclass
  class Odd:
    table: dict = dataclasses.field(default_factory=dict)
    """A table."""

  with pytest.raises(TypeError, match="Odd.table: no flag"):
    settings.define_flags(Odd, flag_values=flags.FlagValues())


def test_dicts_and_replace_use_flat_names():
  toy = Toy(words=("a",))
  flat = settings.to_dict(toy)
  assert flat["rate"] == 0.25 and flat["words"] == ["a"] and "inner" not in flat
  assert settings.from_dict(Toy, flat) == toy
  assert settings.replace(toy, rate=1.0, count=2) == Toy(2, words=("a",), inner=Inner(1.0))
  with pytest.raises(TypeError, match="no fields"):
    settings.replace(toy, speed=1.0)
  assert PPOConfig().replace(push_dv=0.0, epochs=3).env == dataclasses.replace(
    PPOConfig().env, push_dv=0.0
  )


def test_every_shipped_checkpoint_reads_through_from_dict():
  """Each stored value kept; the settings added since take what training did without them."""
  for motion in ("trot", "canter", "jump", "pace", "stand", "sit"):
    stored = checkpoint.load(checkpoint.shipped_path(motion))["config"]
    config = PPOConfig.from_dict(stored)
    flat = config.to_dict()
    assert {key: flat[key] for key in stored} == stored, motion
    assert config.env.push_duration == 0.1 and config.overlap is False
    if "contact_weight" not in stored:
      assert config.env.contact_weight == 0.0 and config.env.cycle_speed_weight == 0.0
    if "init_from_states" not in stored:
      assert config.env.init_from_states == 0.0 and config.init_state_sources is None
  jump = PPOConfig.from_dict(checkpoint.load(checkpoint.shipped_path("jump"))["config"])
  assert jump.env.init_from_states == 0.35 and jump.init_state_sources[:2] == ("trot", "canter")
  assert jump.hidden == (256, 256)


def test_unknown_keys_are_named_unless_mapped_as_legacy():
  stored = dict(PPOConfig().to_dict(), gate_prior=0.5, pushes=0.1)
  with pytest.raises(
    ValueError, match=r"old\.pt: unknown PPOConfig keys \['gate_prior', 'pushes'\]"
  ):
    PPOConfig.from_dict(stored, where="old.pt")
  config = settings.from_dict(PPOConfig, stored, legacy={"gate_prior": None, "pushes": "push_dv"})
  assert config.env.push_dv == 0.1


def test_a_resumed_run_started_before_the_settings_were_typed(tmp_path, tiny_ppo, tiny_run):
  """A run directory whose checkpoint holds the older, sparser config dict resumes."""
  from tmt_dmc.templates import ppo

  first = ppo.train(tiny_ppo, str(tmp_path), tiny_run(256))
  path = tmp_path / "checkpoint.pt"
  state = checkpoint.load(str(path))
  for key in ("push_duration", "init_state_rows", "overlap", "directive_edges", "init_from_states"):
    del state["config"][key]  # as config_from_flags wrote it
  checkpoint.save(str(path), state)
  resumed = ppo.train(tiny_ppo, str(tmp_path), tiny_run(512, resume=True))
  assert resumed["metadata"]["samples"] == 512 and first["iteration"] + 1 == resumed["iteration"]
  # Another setting is still refused, named.
  with pytest.raises(ValueError, match=r"other settings: \['lmbda'\]"):
    ppo.train(tiny_ppo.replace(lmbda=0.9), str(tmp_path), tiny_run(768, resume=True))
