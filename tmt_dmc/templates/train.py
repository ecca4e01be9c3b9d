"""Trains one template controller with TorchRL PPO on the batched engine.

    python -m tmt_dmc.templates.train --motion=trot
    python -m tmt_dmc.templates.train --motion=trot --resume   # after a kill
    python -m tmt_dmc.templates.train --motion=trot --backend=multiprocess  # a worker per core
    python -m tmt_dmc.templates.train --motion=trot --backend=ray --address=HOST:6379

Built from TorchRL parts, as its `sota-implementations/ppo` scripts are: `Collector`
over `BatchedQuadrupedEnv`, `GAE`, `ClipPPOLoss`, a replay buffer with
`SamplerWithoutReplacement`. Large minibatches keep the update from dominating on a
CPU. Every `--checkpoint_every` iterations the run writes `<run_dir>/checkpoint.pt`
(atomically), so a killed run loses at most one interval; `--ship` copies the final
weights to `tmt_dmc/templates/checkpoints/<motion>.pt`.
"""

import os

import torch
from absl import app, flags
from tensordict import TensorDict

from tmt_dmc import config as settings
from tmt_dmc import motions, utils
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates import run_dir as run_dir_of
from tmt_dmc.templates.config import PPOConfig, RunConfig
from tmt_dmc.templates.ppo import train

FLAGS = flags.FLAGS
flags.DEFINE_string(
  "motion", "trot", "Motion to imitate: a registered name or a .npz clip path (your own)."
)
flags.DEFINE_string("run_dir", None, "Folder for logs and checkpoints (default runs/<motion>).")
flags.DEFINE_string(
  "templates_dir",
  None,
  "Also save the final template as <templates_dir>/<motion>.pt, the folder other commands' "
  "--templates_dir reads.",
)
# Every other training setting, from the fields of `PPOConfig` (its `env` included) and
# `RunConfig`: names, defaults and help.
settings.define_flags(PPOConfig, exclude=("motion",))
settings.define_flags(RunConfig)
flags.DEFINE_bool(
  "overwrite", False, "Replace the run already in --run_dir (its checkpoint and logs)."
)
flags.DEFINE_string(
  "init_from",
  None,
  "Start from this checkpoint's weights ('shipped': the packaged template of --motion); "
  "its samples and hours count towards this run's, and --total_frames/--max_hours are "
  "cumulative.",
)
flags.DEFINE_bool(
  "init_from_other_motion",
  False,
  "Let --init_from be a template of another motion than --motion (a warm start across "
  "motions, such as a template fine-tuned on its own recorded reference, "
  "`templates.record`); the networks must still have this run's shapes.",
)
flags.DEFINE_bool(
  "ship", False, "Copy the final weights to tmt_dmc/templates/checkpoints/ (built-in motions)."
)


def _init_payload():
  if FLAGS.init_from is None:
    return None
  path = FLAGS.init_from
  if path == "shipped":
    path = checkpoint.shipped_path(FLAGS.motion)
  payload = checkpoint.load(path)
  if payload["config"].get("motion") != FLAGS.motion and not FLAGS.init_from_other_motion:
    raise ValueError(
      f"--init_from={path} is a {payload['config'].get('motion')!r} template, not "
      f"{FLAGS.motion!r}; pass --init_from_other_motion to start from it anyway"
    )
  return payload


# Flags that count (at least 1), and the float flags' valid (low, high, low excluded).
COUNTS = ("num_worlds", "steps_per_batch", "total_frames", "epochs", "minibatch")
COUNTS += ("max_episode_steps", "checkpoint_every", "collectors", "ray_collectors")
FRACTION = (0.0, 1.0, False)
RANGES = {
  "max_hours": (0.0, None, True),
  "learning_rate": (0.0, None, True),
  "gamma": FRACTION,
  "lmbda": FRACTION,
  "clip_epsilon": (0.0, None, True),
  "entropy_coef": (0.0, None, False),
  "push_dv": (0.0, None, False),
  "push_interval": (0.0, None, True),
  "init_noise": (0.0, None, False),
  "cycle_speed_grace": (0.0, None, False),
  "init_other_motions": FRACTION,
  "contact_weight": FRACTION,
  "slip_weight": FRACTION,
  "smooth_weight": FRACTION,
  "cycle_speed_weight": FRACTION,
  "cycle_turn_weight": FRACTION,
  "init_from_states": FRACTION,
  "directive_edges": FRACTION,
}


def check_flags():
  """Every count and float flag checked before any work, naming the flag and its range."""
  for name in COUNTS:
    if name in FLAGS:
      utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  utils.check_count("--seed", FLAGS.seed, minimum=0, error=app.UsageError)
  if FLAGS.threads is not None:
    utils.check_count("--threads", FLAGS.threads, error=app.UsageError)
  for name, (low, high, low_open) in RANGES.items():
    if name in FLAGS:
      utils.check_finite(
        f"--{name}", FLAGS[name].value, low, high, low_open=low_open, error=app.UsageError
      )


def prepare_run_dir(run_dir):
  """`run_dir.prepare` for this command's flags (--resume, --overwrite)."""
  run_dir_of.prepare(run_dir, FLAGS.motion, FLAGS.resume, FLAGS.overwrite, error=app.UsageError)


def main(argv):
  del argv
  check_flags()
  torch.set_num_threads(1)
  FLAGS.motion = motions.names_from_flag([FLAGS.motion], "--motion")[0]
  if FLAGS.ship and FLAGS.motion not in motions.MOTIONS:
    raise app.UsageError(
      f"--ship writes the package's built-in templates; {FLAGS.motion!r} is your own motion: "
      "save it with --templates_dir=DIR instead"
    )
  config = settings.from_flags(PPOConfig).replace(motion=FLAGS.motion)
  run_dir = FLAGS.run_dir or os.path.join("runs", FLAGS.motion)
  try:
    init_from = _init_payload()
  except (ValueError, FileNotFoundError) as error:
    raise app.UsageError(f"--init_from: {error}") from error
  prepare_run_dir(run_dir)
  final = train(config, run_dir, settings.from_flags(RunConfig), init_from=init_from)
  shipped = {k: v for k, v in final.items() if k not in ("optimizer", "torch_rng")}
  if FLAGS.ship:
    checkpoint.save(checkpoint.shipped_path(FLAGS.motion), shipped)
  if FLAGS.templates_dir:
    checkpoint.save(os.path.join(FLAGS.templates_dir, f"{FLAGS.motion}.pt"), shipped)
  print(TensorDict(final["metadata"], []))


if __name__ == "__main__":
  app.run(main)
