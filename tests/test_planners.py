"""Task planners: the hole jump's footprint timing and the goal reach's turning circle."""

import types

import numpy as np
import pytest

from tmt_dmc import motions, tasks
from tmt_dmc.tasks import planners
from tmt_dmc.tasks.planners import hole_jump as hole_jump_planner
from tmt_dmc.unified import ComposerRunner, make_controller


@pytest.fixture(scope="module")
def controller():
  return make_controller()


def _footprint(cells=24, takeoff=0.5, landing=1.5, alive=1.0, switch_speed=1.8, **kwargs):
  return planners.JumpFootprint(
    takeoff=np.full(cells, takeoff),
    landing=np.full(cells, landing),
    gap_spread=np.zeros(cells),
    alive=np.full(cells, alive),
    trials=np.full(cells, 4),
    run_speed=1.8,
    jump_speed=kwargs.pop("jump_speed", 2.4),
    switch_speed=switch_speed,
    **kwargs,
  )


def test_room_moves_with_the_torso_and_skips_unsafe_phases(controller):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.6)
  env.reset()
  runner = ComposerRunner(env)
  footprint = _footprint()
  footprint.alive[::2] = 0.0  # every other run phase falls: never chosen
  planner = planners.HoleJumpPlanner(
    controller, runner, footprint=footprint, use_speed_profile=False
  )
  physics, task = env.physics, env.task
  hole = task.arena.holes[0]
  before, after = planner.room(physics, hole)
  dt = runner.control_timestep
  speed = float(physics.data.qvel[0])
  x = task.torso_x(physics) + speed * np.arange(len(before)) * dt
  phases = (task.phase + np.arange(len(before)) * dt / planner.run_period) % 1.0
  cell = np.floor(phases * 24 + 0.5).astype(int) % 24
  safe = cell % 2 == 1
  takeoff_clear, landing_clear = planner.takeoff_clearance_m, planner.landing_clearance_m
  assert takeoff_clear > 0 and landing_clear > 0
  np.testing.assert_allclose(before[safe], hole[0] - (x[safe] + 0.5) - takeoff_clear)
  np.testing.assert_allclose(after[safe], x[safe] + 1.5 - hole[1] - landing_clear)
  assert np.all(np.isneginf(before[~safe])) and np.all(np.isneginf(after[~safe]))
  env.close()


def test_the_run_speed_swing_is_measured_per_phase(controller):
  profile = planners.speed_profile_of(controller, "canter", 1.8, seconds=2.0, worlds=4)
  assert profile.shape == (24,)
  assert abs(profile.mean()) < 1e-9
  assert np.ptp(profile) > 0.05  # the canter surges and brakes within its cycle
  assert planners.speed_profile_of(controller, "canter", 1.8, seconds=2.0, worlds=4) is profile


def test_room_predicts_with_the_mean_speed_whatever_the_swing_of_the_moment(
  controller, monkeypatch
):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.6)
  env.reset()
  runner = ComposerRunner(env)
  swing = 0.1 * np.sin(2 * np.pi * np.arange(24) / 24)
  monkeypatch.setattr(hole_jump_planner, "speed_profile_of", lambda *args, **kwargs: swing)
  planner = planners.HoleJumpPlanner(controller, runner, footprint=_footprint())
  physics, task = env.physics, env.task
  hole = task.arena.holes[0]
  dt = runner.control_timestep
  for phase in (0.1, 0.3, 0.8):
    task.phase = phase
    now = int(np.floor(phase * 24))
    physics.data.qvel[0] = 1.8 + swing[now]  # heading +x: all of it forward
    before, _ = planner.room(physics, hole)
    waits = np.arange(len(before))
    x = hole[0] - before - 0.5 - planner.takeoff_clearance_m  # the predicted torso x
    drift = x - (task.torso_x(physics) + 1.8 * waits * dt)
    # Back in the same phase cell, the swing has integrated to nothing: the torso is where
    # the mean speed puts it; in between it is off by no more than the swing's excursion.
    same = np.floor(((phase + waits * dt / planner.run_period) % 1.0) * 24).astype(int) == now
    assert same[1:].any()
    np.testing.assert_allclose(drift[same], 0.0, atol=1e-9)
    assert np.abs(drift).max() < 0.1 * planner.run_period / np.pi + 1e-3
  env.close()


def test_footprints_are_interpolated_by_the_speed_at_the_switch():
  slow = _footprint(takeoff=0.3, landing=1.0, switch_speed=1.5)
  fast = _footprint(takeoff=0.5, landing=1.4, alive=0.8, switch_speed=2.0)
  fast.alive[3] = np.nan  # never measured: as unsafe as a fall
  cell = np.array([0, 0, 0, 0, 3])
  speed = np.array([1.0, 1.5, 1.75, 2.5, 1.75])
  takeoff, landing, alive = hole_jump_planner._interpolate_by_speed([slow, fast], cell, speed)
  np.testing.assert_allclose(takeoff, [0.3, 0.3, 0.4, 0.5, 0.4])  # held at either end
  np.testing.assert_allclose(landing, [1.0, 1.0, 1.2, 1.4, 1.2])
  np.testing.assert_allclose(alive, [0.8, 0.8, 0.8, 0.8, 0.0])  # the lower of the two


def test_each_hole_gets_the_first_plan_that_clears_it(controller):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.2)
  env.reset()
  short, long = planners.JumpPlan(2.4, 1), planners.JumpPlan(3.0, 2)
  planner = planners.HoleJumpPlanner(
    controller,
    ComposerRunner(env),
    footprints={
      short: _footprint(takeoff=0.3, landing=0.9),  # a 0.6 m gap
      long: [_footprint(takeoff=0.3, landing=1.2, jump_speed=3.0, flight=2)],  # 0.9 m
    },
  )
  assert planner.plans == (short, long)
  clearances = planner.takeoff_clearance_m + planner.landing_clearance_m + 2 * planner.min_room_m
  assert planner.widest_hole(short) == pytest.approx(0.6 - clearances)
  assert planner.plan_for((6.0, 6.2)) == short
  assert planner.plan_for((6.0, 6.0 + 0.6 - clearances + 0.01)) == long
  # Wider than any plan clears: the widest-reaching one is still tried.
  assert planner.plan_for((6.0, 7.5)) == long
  env.close()


def test_bad_plans_are_clear_errors(controller):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.2)
  runner = ComposerRunner(env)
  with pytest.raises(TypeError, match="JumpPlan"):
    planners.HoleJumpPlanner(controller, runner, plans=((3.0, 2),))
  with pytest.raises(
    ValueError, match=r"outside the jump template's directive range \[1.80, 3.00\]"
  ):
    planners.HoleJumpPlanner(controller, runner, plans=(planners.JumpPlan(4.0, 2),))
  with pytest.raises(ValueError, match="counts the jump's flights from 1"):
    planners.JumpPlan(3.0, 0)
  with pytest.raises(ValueError, match="at least one"):
    planners.HoleJumpPlanner(controller, runner, plans=())
  env.close()


def test_footprint_is_measured_in_simulation(controller):
  window = planners.HoleJumpPlanner.jump_window.fget(
    types.SimpleNamespace(lift_phase=planners.flight_of(motions.get("jump"))[0])
  )
  before = (list(controller.switches), controller.steps, dict(controller._arrived))
  random_state = controller.rng.bit_generator.state
  footprint = planners.measure_jump_footprint(controller, omega_range=window, cells=4, worlds=16)
  # The controller is as it was: a cached footprint and a measured one leave it alike.
  assert (controller.switches, controller.steps, controller._arrived) == before
  assert controller.rng.bit_generator.state == random_state and not controller.pending
  assert footprint.trials.sum() == 16 and footprint.cells == 4
  assert np.all((footprint.alive >= 0) & (footprint.alive <= 1))
  flown = np.isfinite(footprint.takeoff)
  assert flown.any()
  # The feet leave the ground ahead of where the torso switched and meet it further on.
  assert np.all(footprint.landing[flown] > footprint.takeoff[flown])
  assert np.all(footprint.takeoff[flown] > 0.0)
  assert footprint.flight == 1 and 0.5 < footprint.switch_speed < 3.0
  with pytest.raises(ValueError, match="no 'gallop' template"):
    planners.measure_jump_footprint(controller, run_motion="gallop")
  with pytest.raises(ValueError, match="counts the jump's flights from 1"):
    planners.measure_jump_footprint(controller, flight=0)
  # The second flight after the switch starts further on than the first.
  second = planners.measure_jump_footprint(
    controller, omega_range=window, cells=1, worlds=16, flight=2
  )
  assert second.flight == 2
  assert second.takeoff[0] > np.nanmean(footprint.takeoff) + 0.3


def test_turn_rate_is_measured_and_follows_the_directive(controller):
  left = planners.achieved_turn_rate(controller, "trot", 0.75, 0.5, seconds=2.0, worlds=2)
  right = planners.achieved_turn_rate(controller, "trot", 0.75, -0.5, seconds=2.0, worlds=2)
  assert left > 0.05 and right < -0.05


def test_a_target_inside_the_turning_circle_is_recognised():
  task = types.SimpleNamespace(heading=lambda physics: 0.0)
  planner = planners.GoalReachPlanner.__new__(planners.GoalReachPlanner)
  planner.runner = types.SimpleNamespace(task=task)
  # Speed 0.6 m/s at 0.3 rad/s: a 2.2 m circle (with the 10% margin) on either side.
  assert planner._inside_turning_circle(None, np.array([0.0, 1.0]), 0.6, 0.3)
  assert planner._inside_turning_circle(None, np.array([0.5, -2.0]), 0.6, 0.3)
  assert not planner._inside_turning_circle(None, np.array([5.0, 0.0]), 0.6, 0.3)
  assert not planner._inside_turning_circle(None, np.array([0.0, 4.6]), 0.6, 0.3)


def test_leap_statistics_measure_the_shipped_jump():
  """The figure that bounds the hole jump: the shipped jump moves forward and leaps a gap
  short of its reference's 0.77 m (docs/tasks.md's explanation, kept honest)."""
  from benchmarks.jump_leap import reference_gap
  from tmt_dmc import templates
  from tmt_dmc.templates.robustness import leap_statistics

  jump = templates.load("jump")
  (row,) = leap_statistics(jump, [2.4], worlds=4, seconds=2.5)
  assert row["flights"] > 0 and row["mean_forward_speed"] > 1.5
  assert 0.3 < row["gap_m"] < reference_gap(jump.motion) + 0.05
  assert abs(reference_gap(jump.motion) - 0.77) < 0.01


def test_lane_keeping_steers_back_onto_the_centre_line(controller):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.2)
  env.reset()
  planner = planners.HoleJumpPlanner(controller, ComposerRunner(env), footprint=_footprint())
  qpos = env.physics.data.qpos[env.task._index.root_qpos]

  def turn(y, yaw):
    qpos[1] = y
    qpos[3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    return planner.lane_turn(env.physics)

  assert turn(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
  assert turn(0.3, 0.0) < 0.0 < turn(-0.3, 0.0)  # left of the line: turn right, and back
  assert turn(0.0, 0.2) < 0.0 < turn(0.0, -0.2)  # heading off it: turn back
  assert turn(0.3, -np.arctan2(0.3, planner.lookahead_m)) == pytest.approx(0.0, abs=1e-9)
  assert turn(5.0, 0.0) == pytest.approx(-0.5)  # within the directive's range
  env.close()


def test_goal_reach_walks_back_on_after_resting_off_the_target():
  requests = []
  controller = types.SimpleNamespace(
    pending={}, steps=0, request=lambda runner, world, motion, directive: requests.append(motion)
  )
  task = types.SimpleNamespace(
    radius=0.5,
    resting=("stand", "sit"),
    motion=types.SimpleNamespace(name="stand"),
    _index=types.SimpleNamespace(root_qvel=slice(0, 6)),
  )
  runner = types.SimpleNamespace(task=task, control_timestep=0.025)
  planner = planners.GoalReachPlanner(controller, runner)
  planner._steer = lambda physics, motion: np.array([0.75, 0.0])
  physics = types.SimpleNamespace(data=types.SimpleNamespace(qvel=np.zeros(6)))
  planner.state = "rest"
  task.distance = lambda physics: 0.3  # at rest inside the radius: stays
  for _ in range(40):
    planner.step(physics)
  assert planner.state == "rest" and not requests
  task.distance = lambda physics: 0.9  # at rest outside it: after half a second, back on
  for _ in range(19):
    planner.step(physics)
  assert planner.state == "rest"
  planner.step(physics)
  assert planner.state == "move" and requests == ["trot"] and planner.retries == 1


def test_goal_reach_lets_the_start_motion_settle_before_the_far_one():
  requests = []
  controller = types.SimpleNamespace(
    pending={}, steps=0, request=lambda runner, world, motion, directive: requests.append(motion)
  )
  task = types.SimpleNamespace(motion=types.SimpleNamespace(name="trot"))
  task.distance = lambda physics: 8.0  # far, and (below) facing it: the canter's case
  runner = types.SimpleNamespace(task=task, control_timestep=0.025, directive=np.zeros((1, 2)))
  planner = planners.GoalReachPlanner(controller, runner, start_settle_s=1.0)
  planner._error = lambda physics: 0.2
  planner._steer = lambda physics, motion: np.array([1.0 if motion == "trot" else 2.0, 0.3])
  physics = types.SimpleNamespace(data=types.SimpleNamespace(time=0.0))
  for step in range(40):  # the first second: steered on the start motion, no switch
    physics.data.time = step * 0.025
    planner.step(physics)
  assert not requests and planner.state == "start"
  np.testing.assert_allclose(runner.directive[0], [1.0, 0.3])
  physics.data.time = 1.0
  planner.step(physics)
  assert requests == ["canter"] and planner.state == "move"
  # Near the target it asks for the near motion at once: no switch to wait for.
  near = planners.GoalReachPlanner(controller, runner, start_settle_s=1.0)
  near._error, near._steer = planner._error, planner._steer
  task.distance = lambda physics: 3.0
  physics.data.time = 0.0
  near.step(physics)
  assert requests == ["canter", "trot"] and near.state == "move"


def test_a_turn_onto_a_target_behind_is_not_taken_for_circling():
  planner = planners.GoalReachPlanner.__new__(planners.GoalReachPlanner)
  planner.runner = types.SimpleNamespace(control_timestep=0.025)
  planner._progress = []
  window = round(3.0 / 0.025)
  # Turning round at 0.33 rad/s: the distance grows for a while, the error shrinks.
  turning = [planner._circling(5.0 + 0.004 * k, 2.0 - 0.33 * 0.025 * k) for k in range(window + 10)]
  assert not any(turning)
  # Orbiting a target inside the turning circle: no nearer, no better aimed.
  planner._progress = []
  orbiting = [
    planner._circling(1.5 + 0.05 * np.sin(k / 10), 2.0 + 0.1 * np.sin(k / 7))
    for k in range(window + 10)
  ]
  assert orbiting[-1]


@pytest.mark.parametrize("holes", [1, 2])
def test_the_leap_after_a_landing_slows_only_when_a_hole_follows(controller, monkeypatch, holes):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.4, holes=holes, platform_length=6)
  env.reset()
  runner = ComposerRunner(env)
  planner = planners.HoleJumpPlanner(controller, runner, footprint=_footprint(jump_speed=3.0))
  physics, task = env.physics, env.task
  assert planner.settle_speed == 1.8  # the jump's slowest directive
  _, end = task.arena.holes[0]
  task.switch("jump", 0.0, directive=(3.0, 0.0))
  runner.directive[0, 0] = 3.0
  planner.state = "jump"
  controller.pending.clear()
  monkeypatch.setattr(
    hole_jump_planner, "_feet", lambda task, physics: (np.full(4, end + 0.5), np.ones(4, bool))
  )
  planner.step(physics)  # landed beyond the hole
  assert runner.directive[0, 0] == (1.8 if holes == 2 else 3.0)
  with pytest.raises(ValueError, match="settle_speed 5.0 m/s is outside the jump"):
    planners.HoleJumpPlanner(controller, runner, footprint=_footprint(), settle_speed=5.0)
  env.close()


def test_hole_jump_lets_the_start_motion_settle_before_the_run(controller, monkeypatch):
  env = tasks.load("hole_jump", random_state=0, hole_width=0.4)
  env.reset()
  runner = ComposerRunner(env)
  planner = planners.HoleJumpPlanner(controller, runner, footprint=_footprint())
  requests = []
  monkeypatch.setattr(planner, "_request", lambda motion, *args, **kwargs: requests.append(motion))
  physics = env.physics
  start = env.task.motion.name
  for _ in range(39):  # the first second: on the start motion, kept on the lane, no switch
    planner.step(physics)
    env.step(controller.act(runner)[0])
  assert not requests and planner.state == "start" and env.task.motion.name == start
  while physics.data.time < 1.0:
    env.step(controller.act(runner)[0])
  planner.step(physics)
  assert requests == ["canter"] and planner.state == "run"
  env.close()


def test_make_controller_passes_options_and_refuses_a_missing_tensor(tmp_path):
  reliable = make_controller(("trot", "canter"), route=True, speed_ramp=1.0)
  assert reliable.route and reliable.speed_ramp == 1.0
  assert not make_controller(("trot", "canter")).route  # the paper's default
  with pytest.raises(FileNotFoundError, match="tmt_dmc.tensor.build --vocab=trot,canter"):
    make_controller(("trot", "canter"), tensor_path=str(tmp_path / "none.npz"))


def test_goal_reach_picks_its_motions_by_their_speeds():
  """Far, near and rest come from the vocabulary's nominal speeds, for either character."""
  from tmt_dmc.tasks import goal_reach

  assert goal_reach.motion_roles(goal_reach.VOCABULARY) == ("canter", "trot", "stand")
  biped = ("biped_stand", "biped_jog", "biped_walk")
  assert goal_reach.motion_roles(biped) == ("biped_jog", "biped_walk", "biped_stand")
  assert goal_reach.resting_motions(("sit", "trot", "stand")) == ("sit", "stand")
  with pytest.raises(ValueError, match="stays in place"):
    goal_reach.motion_roles(("trot", "canter"))
  with pytest.raises(ValueError, match="moving motion"):
    goal_reach.motion_roles(("stand", "sit"))


def test_goal_reach_puts_the_vocabularys_character_on_the_floor():
  from tmt_dmc import characters

  env = tasks.load("goal_reach", vocabulary=("biped_walk", "biped_stand"), random_state=0)
  assert type(env.task.walker) is type(characters.get("biped").walker())
  assert env.task.resting == ("biped_stand",)
  env.reset()
  env.close()


def test_a_flight_that_lands_behind_its_take_off_is_a_failed_trial():
  from tmt_dmc.tasks.planners import jump_footprint

  # Two worlds, four feet: all down, then 6 steps in the air, then all down again.
  contacts = np.ones((16, 2, 4), dtype=bool)
  contacts[5:11] = False
  feet_x = np.zeros((16, 2, 4))
  feet_x[:5] = 0.3  # where the feet leave the ground
  feet_x[11:, 0] = 0.9  # world 0 lands ahead: a leap
  feet_x[11:, 1] = 0.1  # world 1 comes down behind where it left: a stumble
  ok = np.ones(2, dtype=bool)
  takeoff, landing = jump_footprint._flight_edges_per_world(contacts, feet_x, ok, 1)
  assert ok.tolist() == [True, False]
  np.testing.assert_allclose([takeoff[0], landing[0]], [0.3, 0.9])
  assert np.isnan(takeoff[1]) and np.isnan(landing[1])
