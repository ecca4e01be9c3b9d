r"""Would a tensor conditioned on the destination's speed pick better cells? A measurement.

    python -m experiments.speed_conditioning --pairs=sit:jump,pace:jump,stand:canter \
      --json_out=benchmarks/results/tensor_verification/speed_conditioning.json

The shipped tensor's samples draw the destination's speed directive at random over its
range, so its Q averages over speeds, and the unified controller uses one (φ, ω) per pair
whatever speed is asked. The failures left (`benchmarks/results/tensor_verification/`)
lie at one end of the speed range. For each pair and each quarter of the destination's
speed range, this fills a small tensor of the pair alone with speeds drawn only from that
quarter, and takes its argmax of Q. Both that pick and the shipped tensor's pick are then
simulated on fresh samples (another seed) at speeds from the same quarter. The score is
the fraction alive and stable within 3 s, as in `tensor.evaluate`. The switches fall on
the cells' grid phases, as in population.
"""

import json
import time

import numpy as np
import torch
from absl import app, flags
from tqdm import tqdm

from tmt_dmc import motions, templates, utils
from tmt_dmc.sim.env import directive_range
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tensor import storage, success, transitions
from tmt_dmc.tensor.quality import quality
from tmt_dmc.tensor.transition_tensor import TransitionTensor

FLAGS = flags.FLAGS
flags.DEFINE_list("vocab", ["trot", "canter", "jump", "pace", "stand", "sit"], "The tensor's.")
flags.DEFINE_string("tensor", None, "Tensor whose picks to compare (default: the shipped one).")
flags.DEFINE_list("pairs", ["sit:jump", "pace:jump", "stand:canter"], "source:destination.")
flags.DEFINE_integer("bins", 4, "Quarters (or other parts) of the destination's speed range.")
flags.DEFINE_integer("repetitions", 8, "Samples per cell and speed bin for the conditioned pick.")
flags.DEFINE_integer("trials", 256, "Fresh samples per pick and speed bin to score it.")
flags.DEFINE_integer("seed", 0, "Seed of the conditioned tensors; scoring uses seed + 1.")
flags.DEFINE_integer("num_worlds", 256, "Samples simulated together.")
flags.DEFINE_string("json_out", None, "Where to write the results.")

SETTLE_S = 3.0  # as tensor.evaluate's trials: stable within 3 s


def simulate(worlds, loaded, steady, samples, speeds, rng, settings):
  """Outcomes of samples (source, phase, destination, phase) at the destination `speeds`."""
  out = {key: [] for key in ("alive", "diverged", "duration", "effort", "accuracy")}
  for start in range(0, len(samples), FLAGS.num_worlds):
    chunk = samples[start : start + FLAGS.num_worlds]
    count = len(chunk)
    padded = np.resize(chunk, (FLAGS.num_worlds, 4))
    speed = np.resize(speeds[start : start + FLAGS.num_worlds], FLAGS.num_worlds)
    turn = rng.uniform(settings["turn"][0], settings["turn"][1], FLAGS.num_worlds)
    worlds.rng = np.random.default_rng([int(rng.integers(2**31)), start])
    outcome = transitions.simulate(
      worlds,
      loaded,
      padded[:, 0].astype(int),
      padded[:, 1],
      padded[:, 2].astype(int),
      padded[:, 3],
      steady,
      destination_directive=np.stack([speed, turn], axis=1),
    )
    for key in out:
      out[key].append(getattr(outcome, key)[:count])
  return {key: np.concatenate(value) for key, value in out.items()}


def score(outcome):
  valid = ~outcome["diverged"]
  ok = outcome["alive"] & np.isfinite(outcome["duration"]) & (outcome["duration"] <= SETTLE_S)
  return float(ok[valid].mean())


def main(argv):
  del argv
  torch.set_num_threads(1)
  vocabulary = tuple(FLAGS.vocab)
  try:
    pairs = success.parse_pairs(FLAGS.pairs, vocabulary)
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  loaded = {name: templates.load(name) for name in vocabulary}
  tensor = storage.load_for(loaded, FLAGS.tensor)
  steady = tensor.metadata["steady_state"]
  tables = quality(tensor)
  P, Q = tensor.source_cells, tensor.destination_cells
  worlds = SwitchingWorlds(vocabulary, FLAGS.num_worlds, seed=FLAGS.seed)
  results = {}
  started = time.time()
  try:
    for source, destination in tqdm(pairs, desc="speed conditioning: pairs"):
      m, n = vocabulary.index(source), vocabulary.index(destination)
      low, high = directive_range(motions.get(destination))
      if high[0] <= low[0]:
        raise app.UsageError(f"{destination} has no speed range to condition on")
      settings = {"turn": (low[1], high[1])}
      edges = np.linspace(low[0], high[0], FLAGS.bins + 1)
      shipped = np.unravel_index(np.argmax(tables.quality[m, :, n, :]), (P, Q))
      rows = []
      for b in range(FLAGS.bins):
        rng = np.random.default_rng([FLAGS.seed, m, n, b])
        # The pair's small tensor at this bin's speeds: every cell, `repetitions` times.
        i, j, r = np.meshgrid(np.arange(P), np.arange(Q), np.arange(FLAGS.repetitions))
        i, j, r = i.ravel(), j.ravel(), r.ravel()
        samples = np.stack([np.full(i.size, m), i / P, np.full(i.size, n), j / Q], axis=1)
        speeds = rng.uniform(edges[b], edges[b + 1], i.size)
        outcome = simulate(worlds, loaded, steady, samples, speeds, rng, settings)
        conditioned = TransitionTensor.empty(vocabulary, P, Q, FLAGS.repetitions)
        conditioned.set_samples(m, n, i, j, r, **outcome)
        picked = quality(conditioned).quality[m, :, n, :]
        pick = np.unravel_index(np.argmax(picked), (P, Q))
        # Both picks on fresh samples at this bin's speeds.
        fresh = np.random.default_rng([FLAGS.seed + 1, m, n, b])
        row = {"speed": [float(edges[b]), float(edges[b + 1])]}
        for name, (ci, cj) in (("shipped_pick", shipped), ("conditioned_pick", pick)):
          cells = np.tile([[m, ci / P, n, cj / Q]], (FLAGS.trials, 1))
          speeds = fresh.uniform(edges[b], edges[b + 1], FLAGS.trials)
          row[name] = {
            "cell": [int(ci), int(cj)],
            "success": score(simulate(worlds, loaded, steady, cells, speeds, fresh, settings)),
          }
        rows.append(row)
        print(
          f"{source}->{destination} {edges[b]:.2f}-{edges[b + 1]:.2f} m/s: shipped "
          f"{row['shipped_pick']['cell']} {row['shipped_pick']['success']:.3f}, conditioned "
          f"{row['conditioned_pick']['cell']} {row['conditioned_pick']['success']:.3f}"
        )
      results[f"{source}:{destination}"] = rows
  finally:
    worlds.close()
  result = {
    "tensor": {"grid": list(tensor.shape[1:]), "seed": tensor.metadata.get("seed")},
    "bins": FLAGS.bins,
    "repetitions": FLAGS.repetitions,
    "trials": FLAGS.trials,
    "seed": FLAGS.seed,
    "wall_s": time.time() - started,
    "pairs": results,
    "code_version": utils.code_version(),
  }
  print(json.dumps({k: v for k, v in result.items() if k != "pairs"}, indent=2))
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, result)


if __name__ == "__main__":
  app.run(main)
