"""The tiny configurations the tests share: a few worlds, a few steps, small networks.

Fixtures return frozen settings; a test changes one with `.replace(...)` (`PPOConfig`'s
takes its `env` fields by name too) or `dataclasses.replace`.
"""

import dataclasses
import fcntl
import os
import tempfile
from pathlib import Path

import pytest

from tmt_dmc.sim import EnvConfig
from tmt_dmc.templates.config import PPOConfig, RunConfig
from tmt_dmc.tensor.population import PopulationConfig

# The test command hands out work with `--dist=loadgroup`: a test that uses a module
# fixture runs with its file's other tests on one worker (the fixture built once), as do
# the files whose tests depend on their order (`WHOLE_FILES`); every other test is a unit
# of its own, so that the two workers share a long file's tests. pytest-xdist hands units
# out in collection order (its reordering by size is turned off in `pytest_configure`), and
# a long unit handed out last runs alone while the other worker idles: the longest go first.
WHOLE_FILES = ("test_docs_snippets.py",)
LONGEST_TESTS = (
  "test_ray.py",
  "test_compare.py::test_quick_run_writes_a_traceable_table",
  "test_sac.py::test_sac_raises_the_reward_it_starts_learning_from",
  "test_templates.py::test_training_improves_the_reward",
  "test_templates.py::test_training_with_worker_processes_replays_under_a_seed",
  "test_throughput.py",
  "test_population.py::test_build_command_line_writes_a_complete_tensor",
  "test_baselines.py",
  "test_templates.py::test_resume_after_kill",
  "test_demo.py",
  "test_figure_scripts.py",
  "test_user_motion.py",
  "test_failure_behaviour.py",
  "test_viewer.py",
  "test_population.py",
)


def _uses_a_module_fixture(item):
  definitions = getattr(item, "_fixtureinfo", None)
  if definitions is None:
    return False
  return any(
    d.scope in ("module", "class", "package")
    for defs in definitions.name2fixturedefs.values()
    for d in defs
  )


def pytest_collection_modifyitems(config, items):
  """Groups the tests that must share a worker (see `WHOLE_FILES`) and starts the longest
  (`LONGEST_TESTS`, a file or a test of it) first, the rest in their own order."""
  for item in items:
    if item.path.name in WHOLE_FILES or _uses_a_module_fixture(item):
      item.add_marker(pytest.mark.xdist_group(item.path.name))

  def rank(item):
    name = f"{item.path.name}::{item.originalname}"
    ranks = [i for i, prefix in enumerate(LONGEST_TESTS) if name.startswith(prefix)]
    return ranks[0] if ranks else len(LONGEST_TESTS)

  items.sort(key=rank)  # stable: the rest keep their order


def pytest_configure(config):
  """Each pytest-xdist worker on its own share of the cores, its subprocesses too (they
  inherit the affinity): the physics, the PPO update and the population default to the
  cores a process may use (`utils.available_cores`), and two workers each running two
  torch threads on two cores lose about a third of their time waiting on each other."""
  if hasattr(config.option, "loadscopereorder"):
    config.option.loadscopereorder = False  # keep the order `pytest_collection_modifyitems` gives
  worker, count = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get("PYTEST_XDIST_WORKER_COUNT")
  if not (worker and count and hasattr(os, "sched_setaffinity")):
    return
  cores = sorted(os.sched_getaffinity(0))
  index, count = int(worker.removeprefix("gw")), int(count)
  if len(cores) >= count:
    share = cores[index * len(cores) // count : (index + 1) * len(cores) // count]
    os.sched_setaffinity(0, share)


# A template trained for a few hundred frames: 16 worlds, 16 steps a batch, 2x32 networks,
# on the training task without pushes (short episodes, some started in other motions).
TINY_PPO = PPOConfig(
  num_worlds=16,
  steps_per_batch=16,
  epochs=2,
  minibatch=128,
  hidden=(32, 32),
  env=EnvConfig(max_episode_steps=100, init_other_motions=0.2, init_noise=0.03),
)
# The untrained stand-ins of the population tests: 8 worlds, one epoch, 2x16 networks, on
# the plain imitation task (no pushes, no noise, every episode on the motion's own cycle).
TINY_TEMPLATE_PPO = PPOConfig(
  num_worlds=8,
  steps_per_batch=8,
  epochs=1,
  minibatch=64,
  hidden=(16, 16),
  env=EnvConfig(max_episode_steps=50),
)
# A run of a few iterations: no progress bar, no time limit to speak of.
TINY_RUN = RunConfig(total_frames=256, max_hours=1.0, progress=False)
# A 2x2 grid, 2 samples a cell, short warm-up and horizon, 8 worlds for the steady states.
TINY_POPULATION = PopulationConfig(
  source_cells=2,
  destination_cells=2,
  repetitions=2,
  seed=3,
  num_worlds=4,
  steady_worlds=8,
  warmup_s=0.25,
  horizon_s=1.5,
  progress=False,
)


@pytest.fixture(scope="session")
def tiny_ppo():
  return TINY_PPO


@pytest.fixture(scope="session")
def tiny_template_ppo():
  return TINY_TEMPLATE_PPO


@pytest.fixture(scope="session")
def tiny_run():
  """A function of the frames (and any other `RunConfig` fields) giving a tiny run."""

  def run(total_frames=TINY_RUN.total_frames, **changes):
    return dataclasses.replace(TINY_RUN, total_frames=total_frames, **changes)

  return run


@pytest.fixture(scope="session")
def rehash_checkpoint():
  """A function that rewrites a run's checkpoint as if its motion's reference had changed
  since it was trained (another motion hash)."""

  def rehash(path):
    from tmt_dmc.templates import checkpoint

    saved = checkpoint.load(str(path))
    saved["metadata"]["motion_hash"] = "0123456789abcdef"
    checkpoint.save(str(path), saved)

  return rehash


@pytest.fixture(scope="session")
def make_tiny_templates(tmp_path_factory, tiny_template_ppo, tiny_run):
  """A function of motion names: a {name: TemplateController} of barely trained stand-ins
  (`TINY_TEMPLATE_PPO` for 64 frames each)."""
  from tmt_dmc.templates import TemplateController, ppo

  def make(names):
    out = {}
    for name in names:
      config = tiny_template_ppo.replace(motion=name)
      payload = ppo.train(config, str(tmp_path_factory.mktemp(name)), tiny_run(64))
      out[name] = TemplateController(payload)
    return out

  return make


@pytest.fixture(scope="session")
def tiny_population():
  return TINY_POPULATION


@pytest.fixture(scope="module")
def local_ray():
  """A local Ray instance of 2 CPUs for a module's tests, one at a time across
  pytest-xdist's workers: two instances started together on one machine compete for its
  ports and cores."""
  ray = pytest.importorskip("ray")
  # Ray starts its workers at niceness 15: beside the other test worker (at 0) they would
  # get almost no CPU.
  patch = pytest.MonkeyPatch()
  patch.setenv("RAY_worker_niceness", "0")
  lock_path = Path(tempfile.gettempdir()) / "tmt_dmc_tests_ray.lock"
  with open(lock_path, "w") as lock:
    fcntl.flock(lock, fcntl.LOCK_EX)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
      yield ray
    finally:
      ray.shutdown()
      patch.undo()


@pytest.fixture(scope="session")
def logged_rewards():
  """A function of a run folder: the reward per step its training logged, one value per
  iteration (its CSV logger's `reward_per_step.csv`)."""
  import csv
  import glob
  import os

  def rewards(run_dir):
    pattern = os.path.join(str(run_dir), "**", "reward_per_step.csv")
    (path,) = glob.glob(pattern, recursive=True)
    with open(path) as handle:
      return [float(row[1]) for row in csv.reader(handle)]

  return rewards
