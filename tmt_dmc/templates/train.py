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

import glob
import os
import shutil

import torch
from absl import app, flags
from tensordict import TensorDict

from tmt_dmc import motions, utils
from tmt_dmc.sim import observations
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates.ppo import BACKENDS, train

FLAGS = flags.FLAGS
flags.DEFINE_enum("motion", "trot", list(motions.MOTIONS), "Motion to imitate.")
flags.DEFINE_string("run_dir", None, "Folder for logs and checkpoints (default runs/<motion>).")
flags.DEFINE_integer("num_worlds", 256, "Batched worlds.")
flags.DEFINE_integer("steps_per_batch", 32, "Control steps per world per iteration.")
flags.DEFINE_integer("total_frames", 20_000_000, "Frames (samples) to train for.")
flags.DEFINE_float("max_hours", 0.75, "Stop after this much wall-clock time.")
flags.DEFINE_integer("epochs", 4, "PPO epochs per iteration.")
flags.DEFINE_integer("minibatch", 2048, "PPO minibatch size.")
flags.DEFINE_float("learning_rate", 3e-4, "Adam learning rate (annealed linearly).")
flags.DEFINE_float("gamma", 0.97, "Discount.")
flags.DEFINE_float("lmbda", 0.95, "GAE lambda.")
flags.DEFINE_float("clip_epsilon", 0.2, "PPO clip.")
flags.DEFINE_float("entropy_coef", 0.0, "Entropy bonus.")
flags.DEFINE_float("push_dv", 0.5, "Training pushes: torso speed change in m/s.")
flags.DEFINE_float("push_interval", 2.0, "Seconds between pushes.")
flags.DEFINE_integer("max_episode_steps", 400, "Episode length in control steps (10 s).")
flags.DEFINE_float("init_other_motions", 0.2, "Fraction of episodes started in other motions.")
flags.DEFINE_float("init_noise", 0.03, "Initial joint angle noise (rad); velocities scale with it.")
flags.DEFINE_float(
  "contact_weight", 0.0, "Share of the reward for feet down when the reference's are, in [0, 1]."
)
flags.DEFINE_float(
  "cycle_speed_weight",
  0.0,
  "Share of the reward for the forward speed averaged over the last cycle, in [0, 1].",
)
flags.DEFINE_float(
  "cycle_speed_grace", 0.0, "Cycles after a reset that the cycle-mean speed term leaves unscored."
)
flags.DEFINE_bool(
  "init_other_speeds", False, "Start other motions' episodes at random speeds of their range."
)
flags.DEFINE_float(
  "init_from_states",
  0.0,
  "Fraction of episodes started from states of the shipped --init_state_sources templates' "
  "own rollouts (what a switch hands over).",
)
flags.DEFINE_list(
  "init_state_sources",
  None,
  "Templates whose rollouts give --init_from_states starts (default: every other motion); "
  "a repeated motion gets more of them.",
)
flags.DEFINE_float(
  "directive_edges",
  0.0,
  "Fraction of episodes whose speed directive is drawn from the outer tenths of the range.",
)
flags.DEFINE_bool(
  "overlap",
  False,
  "Collect the next batch while the PPO update runs (policy one update behind; more "
  "samples per hour on few cores).",
)
flags.DEFINE_integer("threads", None, "Physics threads (default: all cores).")
flags.DEFINE_integer("seed", 0, "Seed.")
flags.DEFINE_integer("checkpoint_every", 10, "Iterations between checkpoints.")
flags.DEFINE_bool("resume", False, "Continue from <run_dir>/checkpoint.pt.")
flags.DEFINE_bool(
  "overwrite", False, "Replace the run already in --run_dir (its checkpoint and logs)."
)
flags.DEFINE_enum(
  "backend",
  "local",
  list(BACKENDS),
  "Collect in this process (local), in --collectors worker processes on this machine "
  "(multiprocess), or on a Ray cluster (ray).",
)
flags.DEFINE_integer("collectors", 2, "--backend=multiprocess: worker processes (one per core).")
flags.DEFINE_string("address", None, "--backend=ray: the cluster's address (default: start one).")
flags.DEFINE_integer("ray_collectors", 2, "--backend=ray: remote collector workers.")
flags.DEFINE_string(
  "init_from",
  None,
  "Start from this checkpoint's weights ('shipped': the packaged template of --motion); "
  "its samples and hours count towards this run's, and --total_frames/--max_hours are "
  "cumulative.",
)
flags.DEFINE_bool("ship", False, "Copy the final weights to tmt_dmc/templates/checkpoints/.")


def config_from_flags():
  config = {
    "motion": FLAGS.motion,
    "num_worlds": FLAGS.num_worlds,
    "steps_per_batch": FLAGS.steps_per_batch,
    "epochs": FLAGS.epochs,
    "minibatch": FLAGS.minibatch,
    "learning_rate": FLAGS.learning_rate,
    "gamma": FLAGS.gamma,
    "lmbda": FLAGS.lmbda,
    "clip_epsilon": FLAGS.clip_epsilon,
    "entropy_coef": FLAGS.entropy_coef,
    "push_dv": FLAGS.push_dv,
    "push_interval": FLAGS.push_interval,
    "max_episode_steps": FLAGS.max_episode_steps,
    "init_other_motions": FLAGS.init_other_motions,
    "init_noise": FLAGS.init_noise,
    "contact_weight": FLAGS.contact_weight,
    "cycle_speed_weight": FLAGS.cycle_speed_weight,
    "cycle_speed_grace": FLAGS.cycle_speed_grace,
    "init_other_speeds": FLAGS.init_other_speeds,
    "seed": FLAGS.seed,
    "hidden": [256, 256],
    "action_scale": 0.4,
    "observation_size": observations.SIZE,
  }
  if FLAGS.init_from_states > 0.0:  # only then: older runs' configs resume unchanged
    config["init_from_states"] = FLAGS.init_from_states
    config["init_state_sources"] = list(
      FLAGS.init_state_sources or [m for m in motions.MOTIONS if m != FLAGS.motion]
    )
  if FLAGS.directive_edges > 0.0:
    config["directive_edges"] = FLAGS.directive_edges
  if FLAGS.overlap:
    config["overlap"] = True
  return config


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
  "cycle_speed_weight": FRACTION,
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
  if FLAGS.resume and FLAGS.overwrite:
    raise app.UsageError(
      "--resume continues the run in --run_dir, --overwrite replaces it: not both"
    )


def prepare_run_dir(run_dir):
  """Refuses to train over an earlier run in `run_dir` unless --resume (continue it) or
  --overwrite (replace it) says what to do; a resumed run's CSV logs lose the rows logged
  after its checkpoint (a kill between checkpoints), which it is about to log again."""
  saved = os.path.join(run_dir, "checkpoint.pt")
  logs = os.path.join(run_dir, FLAGS.motion)
  if FLAGS.resume:
    if os.path.exists(saved):
      try:
        samples = checkpoint.load(saved)["metadata"]["samples"]
      except (ValueError, KeyError) as error:
        raise app.UsageError(f"--resume: {error}") from error
      trim_logs(logs, samples)
    return
  earlier = [path for path in (saved, logs) if os.path.exists(path)]
  if earlier and not FLAGS.overwrite:
    raise app.UsageError(
      f"--run_dir={run_dir} already holds a run ({', '.join(earlier)}): continue it with "
      "--resume, start a fresh one with another --run_dir, or replace it with --overwrite"
    )
  if os.path.exists(saved):
    os.remove(saved)
  shutil.rmtree(logs, ignore_errors=True)


def trim_logs(logs, samples):
  """Drops the CSV rows of steps after `samples` (and any torn last line) under `logs`."""

  def kept(line):
    try:
      return float(line.split(",", 1)[0]) <= samples and line.endswith("\n")
    except ValueError:
      return False

  for path in glob.glob(os.path.join(logs, "scalars", "*.csv")):
    with open(path) as file:
      lines = file.readlines()
    rows = [line for line in lines if kept(line)]
    if len(rows) != len(lines):
      with utils.atomic_write(path, "w") as file:
        file.writelines(rows)


def main(argv):
  del argv
  check_flags()
  torch.set_num_threads(1)
  config = config_from_flags()
  run_dir = FLAGS.run_dir or os.path.join("runs", FLAGS.motion)
  try:
    init_from = _init_payload()
  except (ValueError, FileNotFoundError) as error:
    raise app.UsageError(f"--init_from: {error}") from error
  prepare_run_dir(run_dir)
  final = train(
    config,
    run_dir,
    FLAGS.total_frames,
    FLAGS.max_hours,
    resume=FLAGS.resume,
    threads=FLAGS.threads,
    checkpoint_every=FLAGS.checkpoint_every,
    backend=FLAGS.backend,
    ray_address=FLAGS.address,
    ray_collectors=FLAGS.ray_collectors,
    collectors=FLAGS.collectors,
    init_from=init_from,
  )
  if FLAGS.ship:
    shipped = {k: v for k, v in final.items() if k not in ("optimizer", "torch_rng")}
    checkpoint.save(checkpoint.shipped_path(FLAGS.motion), shipped)
  print(TensorDict(final["metadata"], []))


if __name__ == "__main__":
  app.run(main)
