"""Population on a Ray cluster: one remote task per shard, retried if its worker dies.

A shard is one population chunk (samples of several pairs and phase cells, in the
seeded order of `population.sample_chunks`). Each task rebuilds the templates from their
checkpoint payloads, simulates its shard exactly as the local backend would, and returns
the outcome arrays; the driver writes them into the tensor as they arrive.
"""

import os

import ray


@ray.remote(max_retries=3)
def _simulate_shard(payloads, chunk, k, settings, fail_once=None):
  from tmt_dmc.sim.switching import SwitchingWorlds
  from tmt_dmc.templates import TemplateController
  from tmt_dmc.tensor.population import simulate_chunk

  if fail_once and not os.path.exists(fail_once):
    with open(fail_once, "w"):
      pass
    os._exit(1)  # a worker dying mid-shard: Ray retries the task elsewhere
  templates = {name: TemplateController(payload) for name, payload in payloads.items()}
  worlds = SwitchingWorlds(
    settings["vocabulary"], settings["num_worlds"], num_threads=1, seed=settings["seed"]
  )
  try:
    return simulate_chunk(worlds, templates, chunk, k, settings)
  finally:
    worlds.close()


def run_chunks(templates, chunks, todo, settings, address=None, fail_once=None):
  """Yields (chunk index, outcomes) for every chunk in `todo`, as shards finish."""
  started_here = not ray.is_initialized()
  if started_here:
    if address:
      ray.init(address=address)
    else:
      ray.init(include_dashboard=False, log_to_driver=False)
  try:
    payloads = ray.put({name: template.payload for name, template in templates.items()})
    futures = {_simulate_shard.remote(payloads, chunks[k], k, settings, fail_once): k for k in todo}
    pending = list(futures)
    while pending:
      done, pending = ray.wait(pending, num_returns=1)
      for ref in done:
        yield futures[ref], ray.get(ref)
  finally:
    if started_here:
      ray.shutdown()
