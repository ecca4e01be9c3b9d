"""Off-screen rendering helpers: frames, labelled contact sheets, videos.

Needs an OpenGL backend; on a machine without a GPU set `MUJOCO_GL=osmesa` (Debian's
`libosmesa6`). The renderer is closed explicitly, so no clean-up traceback at exit.
"""

import os

import imageio.v2 as imageio
import numpy as np
from PIL import Image, ImageDraw

from tmt_dmc import utils


def check_gl():
  """Raises a clear error when no OpenGL backend is configured."""
  if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    raise RuntimeError(
      "rendering needs OpenGL: set MUJOCO_GL=osmesa (and install Debian's libosmesa6) "
      "on a machine without a display"
    )


def camera_names(physics):
  """The names of the cameras of `physics`'s model, in its order."""
  model = physics.model
  return [model.id2name(k, "camera") for k in range(model.ncam)]


def check_camera(physics, camera, name="--camera"):
  """Raises ValueError naming the model's cameras when it has none called `camera`."""
  if isinstance(camera, str) and camera not in camera_names(physics):
    raise ValueError(
      f"{name}: no camera {camera!r}; the cameras: {', '.join(camera_names(physics))}"
    )


def label(frame, text):
  """`frame` with `text` written in its top-left corner."""
  image = Image.fromarray(frame)
  draw = ImageDraw.Draw(image)
  draw.rectangle((0, 0, 8 + 7 * len(text), 16), fill=(0, 0, 0))
  draw.text((4, 2), text, fill=(255, 255, 255))
  return np.asarray(image)


def contact_sheet(rows, row_labels=None):
  """Tiles a list of rows (each a list of equal-sized frames) into one image."""
  tiles = []
  for r, row in enumerate(rows):
    frames = [np.asarray(f) for f in row]
    if row_labels is not None:
      frames[0] = label(frames[0], row_labels[r])
    tiles.append(np.concatenate(frames, axis=1))
  return np.concatenate(tiles, axis=0)


def save_image(path, image):
  with utils.atomic_path(path) as tmp:
    Image.fromarray(np.asarray(image)).save(tmp)


def save_video(path, frames, fps=30):
  """Writes an mp4 (H.264, via imageio-ffmpeg's bundled ffmpeg) or a GIF, atomically."""
  with utils.atomic_path(path) as tmp:
    if path.endswith(".gif"):
      imageio.mimsave(tmp, list(frames), duration=1.0 / fps, loop=0)
    else:
      with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
        for frame in frames:
          w.append_data(np.asarray(frame))
