"""Watch a template: a video of one Composer episode and a footfall diagram.

Runs the Composer imitation task (`tmt_dmc.tasks.imitation`) with the template acting,
so what the video shows is the same task the batched engine trained on. Needs
`MUJOCO_GL=osmesa` on a machine without a display.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tmt_dmc import characters, render  # noqa: E402
from tmt_dmc.sim import observations  # noqa: E402
from tmt_dmc.tasks import imitation  # noqa: E402


def run_episode(
  template,
  seconds=6.0,
  push_dv=0.5,
  push_interval=2.0,
  seed=0,
  directive=None,
  width=480,
  height=360,
  camera="walker/side",
  render_frames=True,
):
  """Frames and per-step contacts, phases and speeds of one Composer episode."""
  if render_frames:
    render.check_gl()
  env = imitation.imitation(
    template.name,
    random_state=seed,
    push_dv=push_dv,
    push_interval=push_interval,
    directive=directive,
    action_scale=template.action_scale,
    environment_kwargs={"time_limit": seconds},
  )
  time_step = env.reset()
  task = env.task
  # The template's character's layout: the module's SLICES are the dog's.
  slices = observations.layout(template.character).slices
  frames, contacts, phases, speeds, pushes = [], [], [], [], []
  try:
    while not time_step.last():
      action = template.act(time_step.observation["observation"])
      time_step = env.step(action)
      obs = time_step.observation["observation"]
      contacts.append(obs[slices["foot_contacts"]].copy())
      phases.append(task.phase)
      speeds.append(obs[slices["torso_velocity"]][0])
      pushes.append(task.pushing)
      if render_frames:
        frame = env.physics.render(height, width, camera_id=camera)
        text = f"{template.name}  t={env.physics.data.time:.2f}s  phase {task.phase:.2f}"
        if task.pushing:
          text += "  PUSH"
        if task.fallen:
          text += "  FALLEN"
        frames.append(render.label(frame, text))
  finally:
    env.close()
  return {
    "frames": frames,
    "contacts": np.asarray(contacts),
    "phases": np.asarray(phases),
    "speeds": np.asarray(speeds),
    "pushes": np.asarray(pushes),
    "directive": task.directive.copy(),
    "fallen": task.fallen,
    "control_timestep": task.control_timestep,
  }


def footfall_diagram(path, episode, motion, cycles=4):
  """Gait diagram: each foot's contact over a few cycles, simulated against the reference."""
  dt = episode["control_timestep"]
  count = min(len(episode["contacts"]), max(1, round(cycles * motion.period / dt)))
  start = len(episode["contacts"]) - count
  time = np.arange(count) * dt
  reference = motion.foot_contacts(episode["phases"][start:], episode["directive"][0])
  feet = characters.get(motion.character).feet
  figure, axes = plt.subplots(2, 1, figsize=(8, 3.6), sharex=True)
  for ax, data, title in (
    (axes[0], episode["contacts"][start:], "simulated"),
    (axes[1], reference, "reference"),
  ):
    for leg in range(len(feet)):
      down = np.asarray(data[:, leg], dtype=bool)
      ax.fill_between(time, leg - 0.4, leg + 0.4, where=down, step="mid", color="#7a4a1e")
    ax.set_yticks(range(len(feet)), [leg.replace("_", " ") for leg in feet])
    ax.set_ylim(-0.6, len(feet) - 0.4)
    ax.set_title(f"{motion.name}: {title} foot contacts", fontsize=9)
  axes[1].set_xlabel("time (s)")
  figure.tight_layout()
  figure.savefig(path, dpi=110)
  plt.close(figure)


def contacts_by_phase_plot(path, by_phase, motion):
  """The phase-averaged gait diagram (`robustness.contacts_by_phase`): per foot, the
  fraction of episodes with the foot down in each twentieth of the cycle, over the
  reference's schedule."""
  template, reference = np.asarray(by_phase["template"]), np.asarray(by_phase["reference"])
  bins = len(template)
  figure, ax = plt.subplots(figsize=(8, 2.8))
  edges = np.arange(bins + 1) / bins
  count = template.shape[1]
  for leg in range(count):
    ax.bar(
      edges[:-1],
      0.8 * template[:, leg],
      width=1 / bins,
      bottom=leg - 0.4,
      align="edge",
      color="#7a4a1e",
      label="simulated, fraction down" if leg == 0 else None,
    )
    ax.step(
      edges,
      leg - 0.4 + 0.8 * np.append(reference[:, leg], reference[-1, leg]),
      where="post",
      color="#1f77b4",
      label="reference" if leg == 0 else None,
    )
  ax.set_yticks(range(count), [name.replace("_", " ") for name in by_phase["feet"]])
  ax.set_xlim(0, 1)
  ax.set_ylim(-0.6, count + 0.2)
  ax.set_xlabel("phase")
  ax.legend(loc="upper right", ncol=2, fontsize=8, frameon=False)
  ax.set_title(f"{motion.name}: foot contacts by phase, all evaluated episodes", fontsize=9)
  figure.tight_layout()
  figure.savefig(path, dpi=110)
  plt.close(figure)


def write_video(template, video_path, diagram_path=None, **kwargs):
  """Runs an episode, writes its video (and gait diagram); returns the episode record."""
  episode = run_episode(template, **kwargs)
  render.save_video(video_path, episode["frames"], fps=round(1.0 / episode["control_timestep"]))
  if diagram_path:
    footfall_diagram(diagram_path, episode, template.motion)
  return episode
