"""Progress that tells the truth: a long job's stages, and bars whose total is where the loop
really stops.

- `Stages`: prints one line as each stage of a job starts, with the seconds since the job
  began (`[  12.3 s] measuring the jump footprints`).
- `bar`: a tqdm bar labelled with its stage and what it counts (`imitation T+C+J: 2 of 8`).
- `BudgetBar`: a bar of frames for a loop that stops at a frame count or a time budget,
  whichever comes first; its total (and so tqdm's ETA) is the frame count at which the loop
  is expected to stop, re-estimated after every batch from the rate so far.
"""

import collections
import math
import sys
import time

from tqdm import tqdm


class Stages:
  """Prints each stage of a job as it starts: `[elapsed s] text`, flushed at once.

  The lines go through `tqdm.write`, so that they do not tear a bar drawn at the time."""

  def __init__(self, clock=time.monotonic, file=None, enabled=True):
    self.clock = clock
    self.file = file
    self.enabled = bool(enabled)
    self.started = clock()
    self.lines = []  # (elapsed s, text) of each stage printed, for a job's summary

  def elapsed(self):
    return self.clock() - self.started

  def __call__(self, text):
    elapsed = self.elapsed()
    self.lines.append((round(elapsed, 3), text))
    if self.enabled:
      tqdm.write(f"[{elapsed:7.1f} s] {text}", file=self.file or sys.stdout)
      (self.file or sys.stdout).flush()


def bar(iterable=None, label="", counts=None, total=None, disable=False, **kwargs):
  """A tqdm bar described as `label: counts` (the stage, then what it counts)."""
  desc = f"{label}: {counts}" if label and counts else (label or counts or None)
  return tqdm(iterable, desc=desc, total=total, disable=disable, dynamic_ncols=True, **kwargs)


def _clock_text(seconds):
  minutes, seconds = divmod(max(0, int(round(seconds))), 60)
  hours, minutes = divmod(minutes, 60)
  return f"{hours}:{minutes:02d}:{seconds:02d}" if hours else f"{minutes}:{seconds:02d}"


def _frames_text(frames):
  frames = int(frames)
  if frames >= 1_000_000:
    return f"{frames / 1e6:.3g}M"
  if frames >= 1_000:
    return f"{frames / 1e3:.3g}k"
  return str(frames)


class BudgetBar:
  """A bar of frames for a loop that stops at `max_frames` or after `max_seconds`, whichever
  comes first, stopping early (as `templates.ppo` does) when one more batch as slow as the
  slowest of the last ten would end past the time budget.

  Its total is the frame count at which the loop is expected to stop: `max_frames`, or fewer
  where the time budget binds, at the batches' mean duration so far; unknown (no total,
  no ETA) until the first batch. Its label says both rules (`stops at 500k frames or 0:36`).
  `spent_frames` and `spent_seconds`: what a resumed run had already spent.
  """

  def __init__(
    self,
    label,
    max_frames,
    max_seconds,
    spent_frames=0,
    spent_seconds=0.0,
    disable=False,
    clock=time.monotonic,
  ):
    self.max_frames = int(max_frames)
    self.max_seconds = float(max_seconds)
    self.spent_frames = int(spent_frames)
    self.spent_seconds = float(spent_seconds)
    self.clock = clock
    self.started = clock()
    self.batches = 0
    self.recent_s = collections.deque(maxlen=10)  # the last batches' durations
    limits = f"stops at {_frames_text(self.max_frames)} frames or {_clock_text(self.max_seconds)}"
    self.description = f"{label} ({limits}, whichever first)" if label else limits
    self.frames = self.spent_frames
    self.tqdm = tqdm(
      total=None,
      initial=self.spent_frames,
      unit="frame",
      unit_scale=True,
      desc=self.description,
      disable=disable,
      dynamic_ncols=True,
    )
    self._last = self.started

  def expected_total(self, frames, elapsed_s, batch_frames):
    """The frame count the loop is expected to stop at, having done `frames` in `elapsed_s`
    seconds (the resumed run's included), in batches of `batch_frames`."""
    if self.batches == 0 or batch_frames <= 0:
      return None
    mean_s = (elapsed_s - self.spent_seconds) / self.batches
    left_s = self.max_seconds - elapsed_s - max(self.recent_s, default=0.0)
    more = 0 if left_s < 0 else math.floor(left_s / max(mean_s, 1e-9)) + 1
    return min(self.max_frames, max(frames, frames + more * batch_frames))

  def update(self, batch_frames, postfix=None):
    """One batch of `batch_frames` done; re-estimates the total."""
    now = self.clock()
    self.batches += 1
    self.recent_s.append(now - self._last)
    self._last = now
    self.frames += int(batch_frames)
    elapsed = self.spent_seconds + now - self.started
    total = self.expected_total(self.frames, elapsed, int(batch_frames))
    self.tqdm.total = total
    self.tqdm.update(int(batch_frames))
    if postfix:
      self.tqdm.set_postfix(postfix, refresh=False)
    return total

  def close(self):
    """The loop stopped: the frames done are the total."""
    if self.batches:
      self.tqdm.total = self.frames
      self.tqdm.refresh()
    self.tqdm.close()
