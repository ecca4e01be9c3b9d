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
from tmt_dmc import motions
from tmt_dmc.templates import checkpoint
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
flags.DEFINE_string(
  "init_from",
  None,
  "Start from this checkpoint's weights ('shipped': the packaged template of --motion); "
  "its samples and hours count towards this run's, and --total_frames/--max_hours are "
  "cumulative.",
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
  if payload["config"].get("motion") != FLAGS.motion:
    raise ValueError(
      f"--init_from={path} is a {payload['config'].get('motion')!r} template, not {FLAGS.motion!r}"
    )
  return payload


def main(argv):
  del argv
  torch.set_num_threads(1)
  FLAGS.motion = motions.names_from_flag([FLAGS.motion], "--motion")[0]
  if FLAGS.ship and FLAGS.motion not in motions.MOTIONS:
    raise app.UsageError(
      f"--ship writes the package's built-in templates; {FLAGS.motion!r} is your own motion: "
      "save it with --templates_dir=DIR instead"
    )
  config = settings.from_flags(PPOConfig).replace(motion=FLAGS.motion)
  run_dir = FLAGS.run_dir or os.path.join("runs", FLAGS.motion)
  final = train(config, run_dir, settings.from_flags(RunConfig), init_from=_init_payload())
  shipped = {k: v for k, v in final.items() if k not in ("optimizer", "torch_rng")}
  if FLAGS.ship:
    checkpoint.save(checkpoint.shipped_path(FLAGS.motion), shipped)
  if FLAGS.templates_dir:
    checkpoint.save(os.path.join(FLAGS.templates_dir, f"{FLAGS.motion}.pt"), shipped)
  print(TensorDict(final["metadata"], []))


if __name__ == "__main__":
  app.run(main)
