"""Growing a tensor's vocabulary: new motions join, the old samples stay bit for bit.

`extend(templates, old, add=("walk",))` is the tensor of the old vocabulary and the added
motions: the old tensor's arrays copied into it unchanged, and only the ordered pairs that
involve an added motion populated, 2(k-1) pairs for the k-th motion where a rebuild
simulates all k(k-1). The new pairs are simulated exactly as the old ones were (the old
tensor's grid, seed, warm-up, horizon, source jitter, worlds per chunk and speed bins), with
the old destinations' steady states, and each added motion's own measured as `build` does.
A template of an old motion that changed since its pairs were simulated is refused, naming
it and the command that rebuilds its pairs (drop it and add it again).

`drop(tensor, ("pace",))` is the tensor without a motion: a pure slice, no simulation.

The added samples are cut into chunks in their own seeded order and each chunk draws
from `[seed, *stream, chunk]`, the stream derived from the vocabulary and the added
motions (a build's chunks draw from `[seed, chunk]`): an extension is deterministic,
resumable chunk by chunk from its output file like `build` (same result bit for bit), and
runs on the local or the Ray backend (`PopulationConfig.backend`). The metadata's `growth`
lists the steps that made the tensor, each with its pairs, samples and population seconds.
"""

import dataclasses
import hashlib
import os
import time

import numpy as np

from tmt_dmc import characters, utils
from tmt_dmc.tensor import population, storage, transitions
from tmt_dmc.tensor.population import PopulationConfig, ResumeRefused
from tmt_dmc.tensor.transition_tensor import FIELDS, TEMPLATE_HASHES, TransitionTensor

GROWTH = "growth"  # the metadata key of the steps that grew (or cut) the tensor
STREAM_TAG = 0x67726F77  # "grow": an extension's generators, apart from any build's
# The settings that decide the samples, read from the old tensor: the flags of each.
PROTOCOL_FLAGS = {
  "source_cells": "--cells",
  "destination_cells": "--cells",
  "repetitions": "--repetitions",
  "seed": "--seed",
  "num_worlds": "--num_worlds",
  "warmup_s": "--warmup_s",
  "horizon_s": "--horizon_s",
  "source_jitter": "--source_jitter",
  "steady_speed_bins": "--steady_speed_bins",
}


def new_pairs(vocabulary, added):
  """The ordered pairs of `vocabulary` that involve a motion of `added`, in its order."""
  return [(m, n) for m in vocabulary for n in vocabulary if m != n and (m in added or n in added)]


def protocol(tensor):
  """{setting: value} of the `PopulationConfig` fields that made `tensor`'s samples, from
  its grid and metadata (a file that predates a setting's record: its default then).

  Raises:
    ValueError: for a tensor with no recorded seed or steady states (not populated).
  """
  metadata = tensor.metadata
  missing = [key for key in ("seed", "steady_state") if key not in metadata]
  if missing:
    raise ValueError(
      f"the tensor of {list(tensor.vocabulary)} records no {missing}: not one that "
      "tensor.build populated, so its protocol is unknown"
    )
  defaults = PopulationConfig()
  bins = population._recorded_speed_bins(tensor)
  return {
    "source_cells": tensor.source_cells,
    "destination_cells": tensor.destination_cells,
    "repetitions": tensor.repetitions,
    "seed": int(metadata["seed"]),
    "num_worlds": int(metadata.get("num_worlds", population.RECORDED_BEFORE["num_worlds"])),
    "warmup_s": float(metadata.get("warmup_s", defaults.warmup_s)),
    "horizon_s": float(metadata.get("horizon_s", defaults.horizon_s)),
    "source_jitter": bool(metadata.get("source_jitter", False)),
    "steady_speed_bins": int(bins if bins is not None else defaults.steady_speed_bins),
    "steady_worlds": int(
      metadata.get("steady_worlds", population.RECORDED_BEFORE["steady_worlds"])
    ),
  }


def stream_of(vocabulary, added):
  """The integers after the seed in the keys of an extension's generators."""
  text = f"{','.join(vocabulary)}>{','.join(added)}"
  return [STREAM_TAG, int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "big")]


def sample_chunks(tensor, added, num_worlds, seed, stream):
  """The samples (m, i, n, j, r) of the pairs involving `added`, in a seeded order, cut
  into chunks of `num_worlds` (`population.sample_chunks` for the whole tensor)."""
  count = len(tensor.vocabulary)
  new = np.isin(np.arange(count), [tensor.index(name) for name in added])
  mask = np.zeros(tensor.shape, dtype=bool)
  mask[new] = True
  mask[:, :, new] = True
  mask[np.arange(count), :, np.arange(count)] = False
  samples = np.stack(np.nonzero(mask), axis=1)
  order = np.random.default_rng([seed, *stream]).permutation(len(samples))
  samples = samples[order]
  return [samples[k : k + num_worlds] for k in range(0, len(samples), num_worlds)]


def rebuild_pairs_command(vocabulary, old_path, changed, added=(), templates_dir=None, out=None):
  """The `tensor.build` command that re-simulates the pairs of `changed` motions of the
  tensor of `vocabulary` at `old_path`: drop them and add them back (with any motions being
  added), or, where fewer than two motions would stay, build the whole vocabulary anew."""
  if len(vocabulary) - len(changed) >= 2:
    command = f"python -m tmt_dmc.tensor.build --extend={old_path or 'OLD.npz'}"
    command += f" --drop={','.join(changed)} --add={','.join([*changed, *added])}"
  else:
    command = f"python -m tmt_dmc.tensor.build --vocab={','.join([*vocabulary, *added])}"
  if templates_dir:
    command += f" --templates_dir={templates_dir}"
  return command + (f" --out={out}" if out else "")


def check_kept_templates(tensor, templates, old_path=None, added=(), templates_dir=None):
  """Raises ValueError naming each motion of `tensor` whose template in `templates` is
  not the one its pairs were simulated with, and the command that rebuilds its pairs."""
  recorded = tensor.metadata.get(TEMPLATE_HASHES) or {}
  changed = [
    name
    for name in tensor.vocabulary
    if name in templates and recorded.get(name) != templates[name].content_hash
  ]
  if changed:
    figures = "; ".join(
      f"{name}: simulated with {recorded.get(name)!r}, given {templates[name].content_hash!r}"
      for name in changed
    )
    command = rebuild_pairs_command(tensor.vocabulary, old_path, changed, added, templates_dir)
    raise ValueError(
      f"{old_path or 'the old tensor'}: the templates of {changed} changed since their pairs "
      f"were simulated ({figures}); its samples of them would not be theirs. Rebuild their "
      f"pairs with {command}"
    )


def drop(tensor, motions_dropped):
  """`tensor` without `motions_dropped`: a pure slice (`storage.select`), no simulation;
  the metadata's `growth` records the step.

  Raises:
    ValueError: for a motion outside the vocabulary, or fewer than two left.
  """
  dropped = tuple(motions_dropped)
  unknown = [name for name in dropped if name not in tensor.vocabulary]
  if unknown:
    raise ValueError(f"cannot drop {unknown}: the tensor's vocabulary is {list(tensor.vocabulary)}")
  kept = [name for name in tensor.vocabulary if name not in dropped]
  result = storage.select(tensor, kept)
  step = {"dropped": list(dropped), "from": list(tensor.vocabulary)}
  result.metadata[GROWTH] = [*result.metadata.get(GROWTH, []), step]
  return result


def extend(
  templates,
  old,
  add=(),
  drop_first=(),
  config=None,
  path=None,
  *,
  old_path=None,
  templates_dir=None,
  _fail_once=None,
):
  """The tensor of `old`'s vocabulary (less `drop_first`) and the `add`ed motions.

  Args:
    templates: {motion: loaded template} of every motion kept and added.
    old: a `TransitionTensor`, or the path of one.
    add: motion names to add, appended to the vocabulary in this order.
    drop_first: motions of `old` to drop before adding (drop a motion and add it again
      to re-simulate its pairs with a new template).
    config: a `PopulationConfig` for how to run (backend, threads, workers, resume,
      progress); its sample settings are replaced by `old`'s (`protocol`).
    path: the output file, saved after every chunk and resumed from (`config.resume`).
    old_path: the file `old` was read from (a path given as `old` is), and
    templates_dir: the folder of the templates, both named in the commands errors suggest.

  Raises:
    ValueError: for unknown or repeated motions, a missing template, a template of a
      kept motion that changed (naming it and the command that rebuilds its pairs), or
      a tensor of another character; `ResumeRefused` for a file at `path` that is not
      this extension, part done.
  """
  started = time.time()
  config = PopulationConfig() if config is None else config
  if not isinstance(config, PopulationConfig):
    raise TypeError(f"config must be a PopulationConfig; got {type(config).__name__}")
  if isinstance(old, str | os.PathLike):
    old_path = os.fspath(old)
    old = storage.load(old_path)
  added = tuple(add)
  if not added and not drop_first:
    raise ValueError("extend needs motions to add or to drop; got neither")
  if len(old.vocabulary) - len(set(drop_first) & set(old.vocabulary)) < 2 and added:
    raise ValueError(
      f"dropping {list(drop_first)} from {list(old.vocabulary)} leaves fewer than two motions, "
      f"no pair to keep: build the tensor of the whole vocabulary instead "
      f"({rebuild_pairs_command(old.vocabulary, old_path, drop_first, added)})"
    )
  base = drop(old, drop_first) if drop_first else old
  if not added:  # a pure slice: no template is run
    if path:
      storage.save(base, path)
    return base
  _check_added(base, added, templates)
  check_kept_templates(base, templates, old_path, added, templates_dir)
  character = templates[added[0]].character.name
  characters.check_same(character, base.metadata.get("character"), "the old tensor")
  config = dataclasses.replace(config, **protocol(base))
  vocabulary = base.vocabulary + added
  stream = stream_of(vocabulary, added)
  hashes = storage.template_hashes(templates, vocabulary)
  if path and config.resume and os.path.exists(path):
    tensor = _resumed(path, base, vocabulary, added, hashes, config)
  else:
    tensor = _grown(base, templates, added, hashes, config, stream)
  plan = {
    "chunks": sample_chunks(tensor, added, config.num_worlds, config.seed, stream),
    "stream": stream,
    "ledger": tensor.metadata[GROWTH][-1],
  }
  return population._fill(tensor, templates, vocabulary, config, path, started, _fail_once, plan)


def _check_added(base, added, templates):
  if len(set(added)) != len(added):
    raise ValueError(f"the motions to add repeat: {list(added)}")
  present = [name for name in added if name in base.vocabulary]
  if present:
    raise ValueError(
      f"{present} are in the tensor already ({list(base.vocabulary)}); drop them first to "
      "re-simulate their pairs"
    )
  storage.check_vocabulary(base.vocabulary + added, "the extended vocabulary")
  missing = [name for name in base.vocabulary + added if name not in templates]
  if missing:
    raise ValueError(f"no template for {missing}; templates given: {sorted(templates)}")


def _grown(base, templates, added, hashes, config, stream):
  """A tensor of `base`'s vocabulary and `added`, holding `base`'s samples bit for bit and
  the added motions' steady states, its `growth` step begun."""
  steady = transitions.steady_state(
    templates,
    added,
    num_worlds=config.steady_worlds,
    seed=config.seed,
    num_threads=config.num_threads,
    speed_bins=config.steady_speed_bins,
  )
  vocabulary = base.vocabulary + added
  pairs = new_pairs(vocabulary, added)
  step = {
    "added": list(added),
    "from": list(base.vocabulary),
    "pairs": len(pairs),
    "samples": len(pairs) * config.source_cells * config.destination_cells * config.repetitions,
    "population_wall_s": 0.0,
    "stream": stream,
    "code_version": utils.code_version(),
  }
  metadata = dict(base.metadata)
  metadata[TEMPLATE_HASHES] = hashes
  metadata["steady_state"] = {**base.metadata["steady_state"], **steady}
  metadata[GROWTH] = [*base.metadata.get(GROWTH, []), step]
  tensor = TransitionTensor.empty(
    vocabulary, config.source_cells, config.destination_cells, config.repetitions, metadata
  )
  k = len(base.vocabulary)
  for name in FIELDS:
    getattr(tensor, name)[:k, :, :k] = getattr(base, name)
  if base.speed is not None:
    tensor.speed = np.full(tensor.shape, np.nan)
    tensor.speed[:k, :, :k] = base.speed
  return tensor


def _resumed(path, base, vocabulary, added, hashes, config):
  """The part-done extension at `path`, checked to be of `base` and `added` with the same
  settings, its copy of `base`'s samples intact; else `ResumeRefused` saying what differs."""
  try:
    tensor = storage.load(path, expected_templates=hashes)
  except ValueError as error:
    raise ResumeRefused(str(error)) from error
  step = (tensor.metadata.get(GROWTH) or [{}])[-1]
  start_over = "delete it, pass --noresume or another --out"
  if tensor.vocabulary != vocabulary or step.get("added") != list(added):
    raise ResumeRefused(
      f"{path} holds {list(tensor.vocabulary)}, not the extension of {list(base.vocabulary)} "
      f"by {list(added)}: {start_over}"
    )
  asked = protocol(tensor)
  population.check_resume(
    tensor,
    path,
    grid=(config.source_cells, config.destination_cells, config.repetitions),
    **{key: getattr(config, key) for key in asked if "cells" not in key and key != "repetitions"},
  )
  k = len(base.vocabulary)
  for name in FIELDS:
    mine, theirs = getattr(tensor, name)[:k, :, :k], getattr(base, name)
    if not np.array_equal(mine, theirs, equal_nan=mine.dtype.kind == "f"):
      raise ResumeRefused(
        f"{path}: its samples of the old pairs ({name}) differ from the old tensor's, which "
        f"changed since the extension began: {start_over}"
      )
  return tensor
