"""Composer tasks: the registry, the hole-jump corridor and its bad input."""

import numpy as np
import pytest

from tmt_dmc import motions, tasks
from tmt_dmc.walkers import quadruped


def test_registry_lists_and_rejects():
  assert "hole_jump" in tasks.ALL_TASKS and "imitation_sit" in tasks.ALL_TASKS
  with pytest.raises(ValueError, match="valid tasks: .*hole_jump"):
    tasks.load("hole_run")


def test_every_task_has_the_same_cameras():
  """walker/side (and the walker's other cameras) frame the walker wherever it goes; every
  arena adds a `top_camera`, as dm_control's floors do."""
  for name in tasks.names():
    env = tasks.load(name, random_state=0)
    model = env.physics.model
    cameras = {model.id2name(k, "camera") for k in range(model.ncam)}
    assert cameras == {"top_camera", "walker/side", "walker/back", "walker/egocentric"}, name
    side = model.name2id("walker/side", "camera")
    assert model.cam_mode[side] != 0, "walker/side must follow the walker (trackcom)"
    env.close()


def test_hole_corridor_geometry():
  env = tasks.load("hole_jump", random_state=0, hole_width=0.6, holes=2)
  env.reset()
  arena = env.task.arena
  assert len(arena.holes) == 2
  for start, end in arena.holes:
    assert end - start == pytest.approx(0.6)
  assert arena.goal_x > arena.holes[-1][1]
  env.close()
  # The platform between holes is the next hole's run-up, as long as asked.
  env = tasks.load("hole_jump", random_state=0, hole_width=0.6, holes=2, platform_length=6.0)
  (_, first_end), (second_start, _) = env.task.arena.holes
  assert second_start - first_end == pytest.approx(6.0)
  env.close()


def test_hole_is_deadly():
  """A walker dropped above the hole falls for real and the episode ends."""
  env = tasks.load("hole_jump", random_state=0, hole_width=1.2)
  env.reset()
  physics, task = env.physics, env.task
  start, end = task.arena.holes[0]
  physics.data.qpos[task._index.root_qpos.start] = 0.5 * (start + end)
  physics.data.qvel[:] = 0.0
  time_step = None
  for _ in range(40):
    time_step = env.step(np.zeros(12))
    if time_step.last():
      break
  assert time_step.last() and task.fallen and not task.success
  env.close()


def test_too_wide_a_hole_is_a_clear_error():
  with pytest.raises(ValueError, match="hole_width must be in"):
    tasks.load("hole_jump", hole_width=3 * quadruped.BODY_LENGTH)


def test_goal_reach_places_targets_in_range():
  env = tasks.load("goal_reach", random_state=0, distance_min=3.0, distance_max=10.0)
  for _ in range(3):
    env.reset()
    assert 3.0 - 1e-6 <= env.task.distance(env.physics) <= 10.0 + 0.1
  env.close()


def test_goal_reach_refuses_a_target_inside_an_obstacle():
  env = tasks.load("goal_reach", random_state=0, obstacles=[(5.0, 0.0, 1.0)])
  env.reset()
  with pytest.raises(ValueError, match="inside the obstacle"):
    env.task.set_target((5.2, 0.3))
  env.close()


def test_imitation_floor_is_large_enough_for_the_whole_episode():
  from tmt_dmc.sim.env import directive_range
  from tmt_dmc.tasks import imitation

  for motion, seconds in (("jump", 20.0), ("jump", 6.0), ("sit", 20.0)):
    env = imitation.imitation(motion, environment_kwargs={"time_limit": seconds})
    half = env.task.root_entity.size
    env.close()
    top_speed = directive_range(motions.get(motion))[1][0]
    # Running flat out in any heading, the walker stays over the rendered floor.
    assert min(half) >= top_speed * seconds
    assert min(half) >= 8.0  # never smaller than dm_control's default
  env = imitation.imitation("trot", floor_half_size=3.0)
  assert tuple(env.task.root_entity.size) == (3.0, 3.0)
  env.close()
  with pytest.raises(ValueError, match="floor_half_size"):
    imitation.imitation("trot", floor_half_size=0.0)
