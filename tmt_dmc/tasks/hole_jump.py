"""Hole jump: run, jump one or more holes, and run on to the end of a corridor.

The paper's motivating task: "to jump over a wide hole and quickly reach the
destination, the character needs to run fast enough, followed by jumping and running
towards the goal." The corridor is a row of platforms (tops at z = 0) with holes between
them; the ground plane lies 10 m below, as in dm_control's `GapsCorridor`, so falling
into a hole is real. The walker starts trotting at the start of the run-up, facing +x.
"""

import numpy as np
from dm_control import composer

from tmt_dmc import characters, utils
from tmt_dmc.tasks import imitation, planners
from tmt_dmc.tasks.imitation import Imitation
from tmt_dmc.tasks.registry import register

# The default hole, m, wherever a hole width is asked for: one body length of the
# Go1-sized walker (the quadruped character's `body_length`), the README's headline width.
BODY_LENGTH = characters.get("quadruped").body_length
HOLE_WIDTH = 0.645
# Holes up to two body lengths: the issue asks for at least 1.5.
MAX_HOLE_WIDTH = 2.0 * BODY_LENGTH
# The motions the planner drives: the run-up, the jump, the run-out.
VOCABULARY = ("trot", "canter", "jump")
_THICKNESS = 0.1


class HoleCorridor(composer.Arena):
  """Platforms along +x separated by holes of `hole_width`."""

  def _build(
    self,
    hole_width=HOLE_WIDTH,
    holes=1,
    run_up=6.0,
    platform_length=4.0,
    width=2.0,
    name="hole_corridor",
  ):
    super()._build(name=name)
    hole_width = float(hole_width)
    if not 0.0 < hole_width <= MAX_HOLE_WIDTH:
      raise ValueError(
        f"hole_width must be in (0, {MAX_HOLE_WIDTH:.3f}] m (two body lengths of "
        f"{BODY_LENGTH} m); got {hole_width}"
      )
    # A whole count: 1.5 would pass `int(holes) >= 1` and then lay a second hole.
    holes = utils.check_count("holes", holes)
    for name, value in (("run_up", run_up), ("platform_length", platform_length)):
      utils.check_finite(name, value, 0.0, low_open=True)
    utils.check_finite("width", width, 0.0, low_open=True)
    self._mjcf_root.visual.headlight.set_attributes(
      ambient=(0.4, 0.4, 0.4), diffuse=(0.8, 0.8, 0.8), specular=(0.1, 0.1, 0.1)
    )
    texture = self._mjcf_root.asset.add(
      "texture",
      name="grid",
      type="2d",
      builtin="checker",
      rgb1=(0.2, 0.3, 0.4),
      rgb2=(0.1, 0.2, 0.3),
      width=300,
      height=300,
      mark="edge",
      markrgb=(0.8, 0.8, 0.8),
    )
    material = self._mjcf_root.asset.add(
      "material",
      name="platform",
      texture=texture,
      texrepeat=(1, 1),
      texuniform=True,
      reflectance=0.1,
    )
    self._mjcf_root.asset.add(
      "texture",
      name="skybox",
      type="skybox",
      builtin="gradient",
      rgb1=(0.4, 0.6, 0.8),
      rgb2=(0, 0, 0),
      width=100,
      height=600,
    )
    self.holes = []
    self.platforms = []
    start, length = -1.0, run_up + 1.0
    for k in range(int(holes) + 1):
      self.platforms.append((start, start + length))
      self._mjcf_root.worldbody.add(
        "geom",
        name=f"platform_{k}",
        type="box",
        material=material,
        pos=(start + length / 2, 0, -_THICKNESS),
        size=(length / 2, width / 2, _THICKNESS),
      )
      if k < holes:
        self.holes.append((start + length, start + length + hole_width))
        start, length = start + length + hole_width, platform_length
    self.goal_x = self.platforms[-1][1] - 1.0
    self._add_top_camera(width)
    # Far below, so that a walker in a hole falls for real.
    self._mjcf_root.worldbody.add(
      "geom", name="abyss", type="plane", pos=(0, 0, -10), size=(200, 200, 1), rgba=(0, 0, 0, 0)
    )
    self.hole_width = hole_width

  def _add_top_camera(self, width, aspect=4.0 / 3.0, padding=1.05):
    """`top_camera`, as a `floors.Floor` has: straight down onto the whole corridor, its
    length across a 4:3 frame (the walker's own cameras, `walker/side` and the others,
    follow the walker in every task)."""
    start, end = self.platforms[0][0], self.platforms[-1][1]
    half_length, half_width = padding * (end - start) / 2, padding * width / 2
    height = 2.0 * max(half_length / aspect, half_width)
    fovy = 2.0 * np.degrees(np.arctan(max(half_length / aspect, half_width) / height))
    self._mjcf_root.worldbody.add(
      "camera", name="top_camera", pos=((start + end) / 2, 0.0, height), fovy=fovy
    )


class HoleJump(Imitation):
  """Cross every hole and reach `goal_x`; falling into a hole ends the episode."""

  def __init__(
    self,
    walker,
    vocabulary=VOCABULARY,
    hole_width=HOLE_WIDTH,
    holes=1,
    run_up=6.0,
    platform_length=4.0,
    **kwargs,
  ):
    """run_up: the first platform's length before the first hole, m; platform_length: the
    length of each platform after a hole (the run-up to the next hole, and the run-out)."""
    arena = HoleCorridor(
      hole_width=hole_width, holes=holes, run_up=run_up, platform_length=platform_length
    )
    # Each seed starts the trot at its own phase: the run-up and take-off timing vary.
    kwargs.setdefault("start_phase", None)
    kwargs.setdefault("directive", (1.0, 0.0))
    super().__init__(
      walker, arena, list(vocabulary), start_position=(0.0, 0.0), start_yaw=0.0, **kwargs
    )

  @property
  def arena(self):
    return self._arena

  def after_step(self, physics, random_state):
    super().after_step(physics, random_state)
    if not self.fallen and self.torso_x(physics) >= self._arena.goal_x:
      self.success = True

  def get_reward(self, physics):
    if self.fallen:
      return 0.0
    # Progress along the corridor, m/s.
    return float(physics.data.qvel[self._index.root_qvel][0])

  def metrics(self, physics):
    return {
      **super().metrics(physics),
      "x": self.torso_x(physics),
    }

  def describe(self):
    return f"hole {self._arena.hole_width:.2f} m"

  def landmarks(self):
    return [(start, end, f"hole {k + 1}") for k, (start, end) in enumerate(self._arena.holes)]


@register(
  "hole_jump",
  vocabulary=VOCABULARY,
  planner=planners.HoleJumpPlanner,
  options=("hole_width", "holes", "run_up", "platform_length"),
)
def hole_jump(
  random_state=None,
  environment_kwargs=None,
  *,
  hole_width=HOLE_WIDTH,
  holes=1,
  run_up=6.0,
  platform_length=4.0,
  vocabulary=VOCABULARY,
  **imitation_kwargs,
):
  """A `composer.Environment` of the hole-jump task.

  Args:
    random_state: seed or `np.random.RandomState` of the episodes (the trot's start phase).
    environment_kwargs: `composer.Environment` settings (default: a 30 s time limit).
    hole_width: width of each hole, m (up to two body lengths, `MAX_HOLE_WIDTH`).
    holes: number of holes.
    run_up: length of the first platform, before the first hole, m.
    platform_length: length of each platform after a hole (the run-up to the next hole,
      and the run-out after the last), m.
    vocabulary: the motions the walker can be switched between (the controller's).
    **imitation_kwargs: further `Imitation` settings (`action_scale`, `push_dv`, ...).
  """
  task = HoleJump(
    imitation.walker_for(vocabulary),
    vocabulary=vocabulary,
    hole_width=hole_width,
    holes=holes,
    run_up=run_up,
    platform_length=platform_length,
    **imitation_kwargs,
  )
  kwargs = {"time_limit": 30.0, "strip_singleton_obs_buffer_dim": True}
  kwargs.update(environment_kwargs or {})
  return composer.Environment(task, random_state=random_state, **kwargs)
