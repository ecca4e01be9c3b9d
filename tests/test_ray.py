"""The Ray backends on one local 2-CPU Ray instance: PPO's RayCollector and the population's
shards. One module, one instance: two started at once compete for ports and cores, and one
started per test paid Ray's start-up and waited on the other's lock."""

import dataclasses
import datetime

import numpy as np
import pytest

from tmt_dmc.templates import ppo
from tmt_dmc.tensor import population

VOCABULARY = ("stand", "sit")


@pytest.fixture(scope="module")
def templates(make_tiny_templates):
  return make_tiny_templates(VOCABULARY)


def test_training_on_a_local_ray_cluster(tmp_path, tiny_ppo, tiny_run, local_ray, monkeypatch):
  """The same PPO loop with TorchRL's RayCollector on a local Ray instance of 2 CPUs."""
  # TorchRL gives the remote workers 60 s to join its weight sync; beside the other test
  # worker on 2 busy cores, their start (importing torch and MuJoCo) can take longer.
  from torchrl.weight_update import _ray

  monkeypatch.setattr(_ray, "_DIST_TIMEOUT", datetime.timedelta(seconds=600))
  config = tiny_ppo.replace(num_worlds=16, steps_per_batch=8)
  payload = ppo.train(config, str(tmp_path), tiny_run(3 * 128, backend="ray", ray_collectors=2))
  assert payload["metadata"]["samples"] == 3 * 128
  assert payload["iteration"] == 3


def test_ray_population_survives_a_dying_worker_and_matches_local(
  templates, tmp_path, tiny_population, local_ray
):
  """Shards on a local 2-CPU Ray instance; the first worker dies mid-shard and is retried."""
  local = population.populate(templates, VOCABULARY, tiny_population)
  marker = tmp_path / "worker_died"
  remote_config = dataclasses.replace(tiny_population, backend="ray")
  remote = population.populate(templates, VOCABULARY, remote_config, _fail_once=str(marker))
  assert marker.exists()  # a worker did die
  for field in ("alive", "diverged", "duration", "effort", "accuracy", "filled"):
    np.testing.assert_array_equal(getattr(remote, field), getattr(local, field), err_msg=field)
