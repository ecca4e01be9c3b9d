"""Growing a tensor (`tensor.growth`): which pairs an extension simulates, the old samples
kept bit for bit, a changed template refused, drop, resume, and loading a grown file.

The simulation is planted: a chunk's outcomes are drawn from its own generator key, so
that these tests check the machinery (which samples, in which order, copied how) in a
fraction of a second; `test_user_motion` extends a tensor with real templates.
"""

import dataclasses
import json
import types

import numpy as np
import pytest

from benchmarks import growth as benchmark
from tmt_dmc import characters
from tmt_dmc.tensor import growth, population, storage, transitions
from tmt_dmc.tensor.population import PopulationConfig
from tmt_dmc.tensor.transition_tensor import TransitionTensor

OLD = ("trot", "pace")
GRID = dict(source_cells=2, destination_cells=2, repetitions=2)
CONFIG = PopulationConfig(
  **GRID, seed=3, num_worlds=4, warmup_s=0.25, horizon_s=1.5, progress=False, workers=1
)
SAMPLES_PER_PAIR = 2 * 2 * 2


def template(name, version="a"):
  """What population reads of a template, when the simulation is planted."""
  return types.SimpleNamespace(
    name=name, content_hash=f"{name}-{version}", character=characters.get("quadruped")
  )


TEMPLATES = {name: template(name) for name in ("trot", "pace", "walk", "pronk")}


def steady(names):
  return {
    name: {"effort_per_cycle": 9.0, "pose_error": 0.2, "contact_agreement": 0.75} for name in names
  }


def planted_chunk(worlds, templates, chunk, k, settings):
  """`population.simulate_chunk`'s outcomes, drawn from the chunk's generator key."""
  count = settings["num_worlds"]
  rng = np.random.default_rng([settings["seed"], *settings.get("stream", ()), k])
  alive = rng.random(count) > 0.3
  return {
    "alive": alive,
    "diverged": np.zeros(count, dtype=bool),
    "duration": np.where(alive, rng.uniform(0.1, 2.0, count), np.nan),
    "effort": rng.uniform(0.5, 2.0, count),
    "accuracy": rng.uniform(0.0, 1.0, count),
    "speed": rng.uniform(0.4, 0.6, count),
  }


@pytest.fixture
def simulated(monkeypatch):
  """The chunks population simulates (each an (K, 5) array of (m, i, n, j, r)), planted."""
  chunks = []

  def record(worlds, templates, chunk, k, settings):
    chunks.append((tuple(settings["vocabulary"]), chunk.copy()))
    return planted_chunk(worlds, templates, chunk, k, settings)

  monkeypatch.setattr(population, "simulate_chunk", record)
  monkeypatch.setattr(transitions, "steady_state", lambda templates, names, **_: steady(names))
  return chunks


@pytest.fixture
def old(simulated):
  """A complete two-motion tensor, as `population.populate` builds it (planted outcomes)."""
  tensor = population.populate(TEMPLATES, OLD, CONFIG)
  simulated.clear()
  return tensor


def pairs_of(chunks):
  samples = [(vocabulary, chunk) for vocabulary, chunk in chunks]
  return [(v[m], v[n]) for v, chunk in samples for m, _, n, _, _ in chunk]


def test_extending_simulates_only_the_new_pairs_and_keeps_the_old_samples(old, simulated, tmp_path):
  path = tmp_path / "grown.npz"
  other = dataclasses.replace(CONFIG, seed=99, source_cells=5)  # the old tensor's settings win
  grown = growth.extend(TEMPLATES, old, add=("walk",), config=other, path=path)
  assert grown.vocabulary == ("trot", "pace", "walk") and grown.is_complete()
  new = {("trot", "walk"), ("walk", "trot"), ("pace", "walk"), ("walk", "pace")}
  assert set(pairs_of(simulated)) == new and len(new) == 2 * (3 - 1)
  samples = np.concatenate([chunk for _, chunk in simulated])
  assert len(samples) == len(new) * SAMPLES_PER_PAIR  # each new sample once, nothing else
  assert len(np.unique(samples, axis=0)) == len(samples)
  assert storage.select(grown, OLD).fingerprint() == old.fingerprint()  # bit for bit
  step = grown.metadata[growth.GROWTH][-1]
  assert step["added"] == ["walk"] and step["from"] == list(OLD)
  assert step["pairs"] == 4 and step["samples"] == 4 * SAMPLES_PER_PAIR
  assert step["population_wall_s"] > 0.0
  assert grown.metadata["population_wall_s"] > old.metadata["population_wall_s"]
  assert (grown.metadata["seed"], grown.source_cells) == (3, 2)
  assert set(grown.metadata["steady_state"]) == {"trot", "pace", "walk"}
  assert grown.metadata["templates"]["walk"] == "walk-a"
  assert storage.load(path).fingerprint() == grown.fingerprint()


def test_a_changed_template_of_an_old_motion_is_refused_naming_it(old, simulated):
  grown = growth.extend(TEMPLATES, old, add=("walk",), config=CONFIG)
  simulated.clear()
  changed = {**TEMPLATES, "pace": template("pace", version="b"), "stand": template("stand")}
  message = (
    r"old\.npz: the templates of \['pace'\] changed since their pairs were simulated "
    r"\(pace: simulated with 'pace-a', given 'pace-b'\).*Rebuild their pairs with python -m "
    r"tmt_dmc\.tensor\.build --extend=old\.npz --drop=pace --add=pace,stand"
  )
  with pytest.raises(ValueError, match=message):
    growth.extend(changed, grown, add=("stand",), config=CONFIG, old_path="old.npz")
  assert not simulated
  # What the message says: drop it, add it back, and only its pairs are simulated anew.
  rebuilt = growth.extend(changed, grown, add=("pace",), drop_first=("pace",), config=CONFIG)
  assert rebuilt.vocabulary == ("trot", "walk", "pace") and rebuilt.is_complete()
  assert set(pairs_of(simulated)) == set(growth.new_pairs(rebuilt.vocabulary, ("pace",)))
  assert storage.select(rebuilt, ("trot", "walk")).fingerprint() == (
    storage.select(grown, ("trot", "walk")).fingerprint()
  )
  assert rebuilt.metadata["templates"]["pace"] == "pace-b"
  with pytest.raises(ValueError, match=r"build the tensor .* --vocab=trot,pace,pace"):
    growth.extend(changed, old, add=("pace",), drop_first=("pace",), config=CONFIG)


def test_drop_is_a_slice_and_adding_back_gives_the_same_tensor(old, simulated):
  grown = growth.extend(TEMPLATES, old, add=("walk",), config=CONFIG)
  simulated.clear()
  dropped = growth.drop(grown, ["walk"])
  assert dropped.vocabulary == OLD and not simulated
  assert dropped.fingerprint() == old.fingerprint()
  assert dropped.metadata[growth.GROWTH][-1] == {
    "dropped": ["walk"],
    "from": list(grown.vocabulary),
  }
  again = growth.extend(TEMPLATES, dropped, add=("walk",), config=CONFIG)
  assert again.fingerprint() == grown.fingerprint()
  middle = growth.drop(grown, ["pace"])
  assert middle.vocabulary == ("trot", "walk")
  np.testing.assert_array_equal(middle.effort, grown.effort[[0, 2]][:, :, [0, 2]])
  with pytest.raises(ValueError, match=r"cannot drop \['jump'\]"):
    growth.drop(grown, ["jump"])
  with pytest.raises(ValueError, match="two or more motions"):
    growth.drop(old, ["pace"])
  with pytest.raises(ValueError, match=r"\['pace'\] are in the tensor already"):
    growth.extend(TEMPLATES, old, add=("pace",), config=CONFIG)


def test_an_extension_resumes_after_a_kill_bit_for_bit(old, simulated, tmp_path):
  whole = growth.extend(TEMPLATES, old, add=("walk",), config=CONFIG)
  simulated.clear()
  path = tmp_path / "grown.npz"
  killed = dataclasses.replace(CONFIG, max_chunks=3)  # "killed" after three of eight chunks
  partial = growth.extend(TEMPLATES, old, add=("walk",), config=killed, path=path)
  assert 0.0 < partial.fill_fraction() < 1.0 and len(simulated) == 3
  resumed = growth.extend(TEMPLATES, old, add=("walk",), config=CONFIG, path=path)
  assert len(simulated) == 4 * SAMPLES_PER_PAIR // CONFIG.num_worlds  # none simulated twice
  assert resumed.fingerprint() == whole.fingerprint()
  assert (
    resumed.metadata[growth.GROWTH][-1]["population_wall_s"]
    > (partial.metadata[growth.GROWTH][-1]["population_wall_s"])
  )
  # A file that is not this extension, or whose copy of the old samples differs, is refused.
  storage.save(partial, path)
  edited = old.copy()
  edited.effort[0, 0, 1, 0, 0] += 1.0
  with pytest.raises(population.ResumeRefused, match=r"old pairs \(effort\) differ"):
    growth.extend(TEMPLATES, edited, add=("walk",), config=CONFIG, path=path)
  with pytest.raises(population.ResumeRefused, match=r"not the extension of"):
    growth.extend(TEMPLATES, growth.drop(whole, ["pace"]), add=("pace",), config=CONFIG, path=path)


def test_load_for_takes_a_grown_file_in_any_order_and_names_what_it_lacks(old, tmp_path):
  grown = growth.extend(TEMPLATES, old, add=("walk",), config=CONFIG)
  path = tmp_path / "grown.npz"
  storage.save(grown, path)
  reordered = storage.load_for({"walk": TEMPLATES["walk"], "trot": TEMPLATES["trot"]}, path)
  assert reordered.vocabulary == ("trot", "walk")  # the file's order, looked up by name
  np.testing.assert_array_equal(reordered.alive, grown.alive[[0, 2]][:, :, [0, 2]])
  assert set(reordered.metadata["templates"]) == {"trot", "walk"}
  whole = storage.load_for({name: TEMPLATES[name] for name in ("walk", "pace", "trot")}, path)
  assert whole.fingerprint() == grown.fingerprint()
  lacking = {"trot": TEMPLATES["trot"], "stand": template("stand")}
  with pytest.raises(ValueError, match=r"not \['stand'\]: add them with .* --add=stand"):
    storage.load_for(lacking, path)


def test_protocol_reads_the_settings_of_a_file_built_before_they_were_recorded():
  legacy = TransitionTensor.empty(
    OLD, 3, 3, 1, metadata={"seed": 0, "steady_state": steady(OLD), "warmup_s": 1.0}
  )
  settings = growth.protocol(legacy)
  assert settings["num_worlds"] == 256 and settings["source_jitter"] is False
  assert settings["steady_speed_bins"] == 1 and settings["source_cells"] == 3
  assert settings["steady_worlds"] == 64
  with pytest.raises(ValueError, match=r"records no \['seed', 'steady_state'\]"):
    growth.protocol(TransitionTensor.empty(OLD, 2, 2, 1))


# ---- benchmarks.growth: its accounting, on the planted simulation --------------------


def planted_success(controller, vocabulary, pairs):
  """evaluate_pairs' figures, planted: each pair's alive fraction at its picked cell."""
  tables = controller.tables
  picked = benchmark.picks(tables, pairs)
  return {
    key: {
      "success_rate": float(
        tables.cell_alive_fraction[
          tables.index(key.split(":")[0]), i, tables.index(key.split(":")[1]), j
        ]
      )
    }
    for key, (i, j) in picked.items()
  }


def test_growth_reports_each_step_and_that_the_old_pairs_stay(simulated, tmp_path):
  start = population.populate(TEMPLATES, OLD, CONFIG)
  result = benchmark.grow(
    TEMPLATES, start, ("walk", "pronk"), CONFIG, out_dir=tmp_path, evaluate=planted_success
  )
  steps = result["steps"]
  assert [len(row["vocabulary"]) for row in steps] == [2, 3, 4]
  assert [row["pairs_populated"] for row in steps] == [2, 4, 6]  # k(k-1), then 2(k-1)
  assert [row["samples"] for row in steps] == [16, 32, 48]
  for row in steps[1:]:
    assert row["old_pairs_unchanged"] == {"samples": True, "picks": True, "success": True}
    assert row["population_hours"] > 0.0
  assert set(steps[2]["success"]) == {
    f"{m}:{n}" for m in steps[2]["vocabulary"] for n in steps[2]["vocabulary"] if m != n
  }
  # Rebuilding costs every pair of each size; extending, the new ones.
  cumulative = [row["cumulative_hours"] for row in steps]
  assert cumulative[0]["extending"] == cumulative[0]["rebuilding"]
  assert cumulative[2]["rebuilding"] > cumulative[2]["extending"]
  assert result["rebuild_cost"].startswith("computed")
  per_pair = steps[2]["rebuild_hours"] / 12
  assert steps[1]["rebuild_hours"] == pytest.approx(per_pair * 6)
  written = json.loads((tmp_path / "growth.json").read_text())
  assert [row["pairs_populated"] for row in written["steps"]] == [2, 4, 6]
  assert storage.load(tmp_path / "tensors" / "trot_pace_walk_pronk.npz").is_complete()
  benchmark.plot(result, tmp_path / "growth.png")
  assert (tmp_path / "growth.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  # The check can fail: a changed sample is seen.
  grown = storage.load(tmp_path / "tensors" / "trot_pace_walk.npz")
  grown.effort[0, 0, 1, 0, 0] += 1.0
  assert not benchmark.samples_unchanged(start, grown)
