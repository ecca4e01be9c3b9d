"""Regenerates the shipped motion clips: `python -m tmt_dmc.motions.export --out_dir=DIR`.

Writes `<name>.npz` (see `tmt_dmc.motions.clip`) for every generated motion of `MOTIONS`,
from the procedural generator, and `<name>@<speed>.npz` for each other stride of a
stride-scaled one. The default directory is the package's own `clips/`, which `motions.get`
reads the built-ins from (a test keeps it in step with the generator). The recorded
built-ins (`RECORDED_MOTIONS`) are not the generator's: their cycles export elsewhere, and
never over the package's recorded clip.
"""

import dataclasses
import os

from absl import app, flags

from tmt_dmc.motions import clip, gait, library

FLAGS = flags.FLAGS
flags.DEFINE_string("out_dir", clip.CLIPS_DIR, "Directory to write the clips into.")
GENERATED_MOTIONS = tuple(m for m in library.MOTIONS if m not in library.RECORDED_MOTIONS)
flags.DEFINE_list("motions", list(GENERATED_MOTIONS), "Motions to export.")
flags.DEFINE_integer("num_samples", None, "Samples per cycle (default: each motion's own).")


def export(out_dir, names=GENERATED_MOTIONS, num_samples=None):
  """Writes the named motions' generated clips into `out_dir`; returns the paths written.

  Args:
    out_dir: directory to write into (created if needed).
    names: motions of `MOTIONS` to export.
    num_samples: samples per cycle; None for each motion's own (`library.num_samples`).

  Raises:
    ValueError: for a recorded motion (`RECORDED_MOTIONS`) into the package's `clips/`,
      whose recorded reference the generator's cycles would replace.
  """
  recorded = [n for n in names if n in library.RECORDED_MOTIONS]
  if recorded and os.path.abspath(out_dir) == os.path.abspath(clip.CLIPS_DIR):
    raise ValueError(
      f"{', '.join(recorded)}: the package's clip is a recorded reference "
      "(templates.record), not the generator's; export the generator's cycles to another "
      "--out_dir"
    )
  os.makedirs(out_dir, exist_ok=True)
  paths = []
  for name in names:
    samples = num_samples or library.num_samples(name)
    params = library.parameters(name)
    strides = [None] + [s for s in library.stride_speeds(name) if abs(s - params.speed) > 1e-9]
    for speed in strides:
      cycle = params if speed is None else dataclasses.replace(params, speed=speed)
      path = os.path.join(out_dir, os.path.basename(clip.clip_path(name, speed)))
      clip.save_clip(gait.Gait(cycle).motion(samples), path)
      paths.append(path)
  return paths


def main(argv):
  del argv
  for path in export(FLAGS.out_dir, FLAGS.motions, FLAGS.num_samples):
    print(f"wrote {path} ({os.path.getsize(path) / 1024:.1f} KiB)")


if __name__ == "__main__":
  app.run(main)
