"""Entry states: states the other templates' own rollouts pass through, to start episodes from.

After a switch, the destination template takes over from whatever state the source
template left, and that is not the source's reference: a trained canter runs with its own
pose errors, speeds and timing. Starting a share of training episodes from states like
these (`BatchedQuadrupedEnv(..., EnvConfig(init_from_states=...), init_states=...)`)
trains a template on the very entries the transition tensor will ask of it.
"""

import collections

import numpy as np

from tmt_dmc import motions
from tmt_dmc.progress import bar as progress_bar
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.templates import controller as template_controller


def template_states(
  sources,
  per_motion=2048,
  seed=0,
  num_worlds=256,
  warmup_cycles=2.0,
  spacing_s=0.1,
  noise=0.02,
  num_threads=None,
  progress=False,
  templates_dir=None,
):
  """(K, nq + nv) qpos|qvel rows from rollouts of the templates of `sources`: the shipped
  ones, or those `templates_dir` holds (`templates.load_all`).

  Each world starts at its motion's reference (random phase and directive, joint noise
  `noise`), runs its template deterministically for `warmup_cycles` cycles, and then gives
  a state every `spacing_s` while it stays up. `sources` may repeat a motion to give it
  more of the rows: `per_motion` rows per mention. Returns the rows and
  {motion: content hash} of the templates used.
  """
  counts = collections.Counter(sources)
  unknown = sorted(set(counts) - set(motions.names()))
  if unknown:
    raise ValueError(f"unknown source motion(s) {unknown}; registered: {motions.names()}")
  if not counts:
    raise ValueError("template_states needs at least one source motion")
  names = tuple(counts)
  loaded = template_controller.load_all(names, templates_dir)
  templates = [loaded[name] for name in names]
  wanted = np.array([counts[name] * int(per_motion) for name in names])
  worlds = SwitchingWorlds(names, num_worlds, num_threads=num_threads, seed=seed)
  # Worlds shared in proportion to the rows wanted from each motion.
  shares = np.ceil(num_worlds * wanted / wanted.sum()).astype(np.int64)
  motion_ids = np.repeat(np.arange(len(names)), shares)[:num_worlds]
  per_world = np.bincount(motion_ids, minlength=len(names))
  dt = worlds.control_timestep
  spacing = max(1, round(spacing_s / dt))
  rows = [[] for _ in names]
  have = np.zeros(len(names), dtype=np.int64)
  bar = progress_bar(
    label=f"entry states from {', '.join(names)}",
    counts="states",
    total=int(wanted.sum()),
    disable=not progress,
  )
  try:
    for _ in range(100):  # rounds of fresh starts; a template that keeps falling stops it
      worlds.reset_to_reference(
        np.arange(num_worlds), motion_ids, worlds.rng.random(num_worlds), noise=noise
      )
      alive = np.ones(num_worlds, dtype=bool)
      warmup = int(np.ceil(warmup_cycles * worlds.periods[motion_ids].max() / dt))
      steps = warmup + spacing * int(np.ceil(wanted / np.maximum(per_world, 1)).max())
      for step in range(steps):
        observation = worlds.observe()
        action = np.zeros((num_worlds, worlds.character.num_joints))
        for k, _, group in worlds.groups():
          action[group] = templates[k].act(observation[group])
        result = worlds.step(action, measure="none")
        alive &= ~(result["fell"] | result["diverged"])
        if step >= warmup and (step - warmup) % spacing == 0:
          state = np.concatenate([worlds.physics.qpos, worlds.physics.qvel], axis=1)
          for k in range(len(names)):
            chosen = np.flatnonzero(alive & (motion_ids == k))[: wanted[k] - have[k]]
            rows[k].append(state[chosen])
            have[k] += len(chosen)
            bar.update(len(chosen))
        if np.all(have >= wanted):
          break
      if np.all(have >= wanted):
        break
    else:
      short = {n: int(h) for n, h, w in zip(names, have, wanted, strict=True) if h < w}
      raise RuntimeError(f"the templates fell too often to give the entry states wanted: {short}")
  finally:
    bar.close()
    worlds.close()
  hashes = {name: t.content_hash for name, t in zip(names, templates, strict=True)}
  return np.concatenate([np.concatenate(r) for r in rows]), hashes
