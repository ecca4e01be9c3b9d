"""Trains one template controller with TorchRL's soft actor-critic (`templates.sac`).

    python -m tmt_dmc.templates.train_sac --motion=biped_stand --templates_dir=my_templates
    python -m tmt_dmc.templates.train_sac --motion=biped_stand --resume   # after a kill

Another training procedure than `tmt_dmc.templates.train`'s PPO, and another network
(two hidden layers of 512, ReLU, a state-dependent scale, twin Q critics), behind the same
template interface: the tensor, the unified controller and `templates.evaluate` load it
like any template. Every `--checkpoint_every` rounds, once the updates start, the run
writes `<run_dir>/checkpoint.pt` (atomically); a resumed run refills its replay buffer
first (see `templates.sac`).
"""

import os

import torch
from absl import app, flags
from tensordict import TensorDict

from tmt_dmc import config as settings
from tmt_dmc import motions, utils
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates import run_dir as run_dir_of
from tmt_dmc.templates.config import RunConfig
from tmt_dmc.templates.sac import SACConfig, train

FLAGS = flags.FLAGS
flags.DEFINE_string(
  "motion", "biped_stand", "Motion to imitate: a registered name or a .npz clip path (your own)."
)
flags.DEFINE_string("run_dir", None, "Folder for logs and checkpoints (default runs/<motion>_sac).")
flags.DEFINE_string(
  "templates_dir", None, "Also save the final template as <templates_dir>/<motion>.pt."
)
flags.DEFINE_bool(
  "overwrite", False, "Replace the run already in --run_dir (its checkpoint and logs)."
)
settings.define_flags(SACConfig, exclude=("motion",))
# The run's budget and bookkeeping; SAC collects in this process, on the lean collector.
settings.define_flags(
  RunConfig, exclude=("backend", "collection", "collectors", "ray_address", "ray_collectors")
)
COUNTS = ("num_worlds", "steps_per_batch", "updates_per_batch", "batch_size", "buffer_size")
COUNTS += ("warmup_frames", "total_frames", "checkpoint_every", "max_episode_steps")


def main(argv):
  del argv
  for name in COUNTS:
    utils.check_count(f"--{name}", FLAGS[name].value, error=app.UsageError)
  utils.check_finite("--max_hours", FLAGS.max_hours, 0.0, low_open=True, error=app.UsageError)
  torch.set_num_threads(1)
  motion = motions.names_from_flag([FLAGS.motion], "--motion")[0]
  try:
    config = settings.from_flags(SACConfig).replace(motion=motion)
  except ValueError as error:
    raise app.UsageError(str(error)) from error
  run_dir = FLAGS.run_dir or os.path.join("runs", f"{motion}_sac")
  run_dir_of.prepare(run_dir, motion, FLAGS.resume, FLAGS.overwrite, error=app.UsageError)
  final = train(config, run_dir, settings.from_flags(RunConfig))
  if FLAGS.templates_dir:
    kept = {k: v for k, v in final.items() if k not in ("optimizer", "torch_rng")}
    checkpoint.save(os.path.join(FLAGS.templates_dir, f"{motion}.pt"), kept)
  print(TensorDict(final["metadata"], []))


if __name__ == "__main__":
  app.run(main)
