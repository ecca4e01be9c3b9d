r"""Template controllers, per motion: training cost and quality, from the shipped files.

Reads each shipped checkpoint's metadata (samples, wall-clock hours, samples per hour)
and, with `--evaluate`, runs `tmt_dmc.templates.evaluate`'s push protocol on it, then
writes one table (Markdown and JSON) with the issue's bars beside the figures.

    python -m benchmarks.templates --evaluate --episodes=100 \
        --json_out=benchmarks/results/templates/summary.json
"""

import json
import os

import torch
from absl import app, flags

from tmt_dmc import motions
from tmt_dmc.templates import checkpoint, controller, fidelity, robustness

FLAGS = flags.FLAGS
flags.DEFINE_list("templates", list(motions.MOTIONS), "Motions to report.")
flags.DEFINE_bool("evaluate", True, "Run the push evaluation on each template.")
flags.DEFINE_integer("episodes", 100, "Evaluation episodes per template.")
flags.DEFINE_float("seconds", 20.0, "Evaluation episode length.")
flags.DEFINE_float("push_dv", 0.5, "Evaluation pushes, m/s.")
flags.DEFINE_integer("seed", 0, "Evaluation seed.")
flags.DEFINE_string("json_out", None, "JSON output; a .md table is written beside it.")
flags.DEFINE_string(
  "from_results", None, "Read each template's evaluation from <dir>/<motion>.json instead."
)
flags.DEFINE_string(
  "fidelity_md",
  None,
  "Also write the evaluations' fidelity table (fidelity.summary_markdown) here.",
)

BARS = {
  "alive_rate": (">=", 0.98),
  "recovery_rate": (">=", 0.95),
  "speed_error": ("<=", 0.1),
  "train_minutes": ("<=", 45.0),
}
# Samples per hour stay in the JSON without a bar: an absolute rate on this machine moves
# from day to day; the throughput bars are ratios to the physics limit
# (`benchmarks.throughput`).


FIDELITY_HEAD = """# Template fidelity: do the templates move like their references?

Unpushed worlds (16 per directive, 4 s measured after a 1 s warm-up, seed {seed}), at the
nominal directive and at the low, nominal and high forward speed of the directive range
(no turn); metrics and bars from `tmt_dmc/templates/fidelity.py` (issue 31), per foot in
the `fidelity` entry of each `<motion>.json` beside this table (`templates.evaluate`, written by
`bash benchmarks/rerun_figures.sh templates`). Per motion the nominal directive's figures
and the worst over the range; ✗ marks a figure that misses its bar.

"""


def meets(name, value):
  if value is None:
    return None
  op, bound = BARS[name]
  return value >= bound if op == ">=" else value <= bound


def report(
  names, evaluate=True, episodes=100, seconds=20.0, push_dv=0.5, seed=0, from_results=None
):
  rows = {}
  for name in names:
    path = checkpoint.shipped_path(name)
    if not os.path.exists(path):
      rows[name] = {"shipped": False}
      continue
    template = controller.load(name)
    meta = template.metadata
    row = {
      "shipped": True,
      "samples": meta["samples"],
      "train_minutes": meta["wall_hours"] * 60.0,
      "samples_per_hour": meta["samples_per_hour"],
      "code_version": meta["code_version"],
    }
    result = None
    if from_results:
      path = os.path.join(from_results, f"{name}.json")
      if os.path.exists(path):
        with open(path) as handle:
          result = json.load(handle)
        if result["checkpoint"]["samples"] != meta["samples"]:
          result = None  # an evaluation of other weights
    elif evaluate:
      result = robustness.evaluate(template, episodes, seed, seconds, push_dv, progress=False)
    if result is not None:
      row.update({k: result[k] for k in ("alive_rate", "recovery_rate", "pose_error")})
      # Older evaluations predate the every-step figure.
      row["recovery_rate_every_step"] = result.get("recovery_rate_every_step")
      row["speed_error"] = result["speed_error"] if template.motion.speed > 0 else None
      row["footfalls"] = result["footfalls"]
      row["reference_footfalls"] = result["reference_footfalls"]
      row["fidelity"] = result.get("fidelity")
    row["bars"] = {k: meets(k, row.get(k)) for k in BARS}
    rows[name] = row
  return rows


def markdown(rows):
  head = (
    "| motion | alive | recovery | recovery, every step | pose err (rad) | speed err (m/s) "
    "| train min | fidelity bars met |"
  )
  lines = [head, "|" + "---|" * 8]
  for name, row in rows.items():
    if not row["shipped"]:
      lines.append(f"| {name} | not trained yet | | | | | | |")
      continue

    def cell(key, fmt, row=row):
      value = row.get(key)
      if value is None:
        return "n/a"
      mark = " ✗" if row["bars"].get(key) is False else ""
      return format(value, fmt) + mark

    lines.append(
      f"| {name} | {cell('alive_rate', '.3f')} | {cell('recovery_rate', '.3f')} | "
      f"{cell('recovery_rate_every_step', '.3f')} | "
      f"{cell('pose_error', '.3f')} | {cell('speed_error', '.3f')} | "
      f"{cell('train_minutes', '.1f')} | {fidelity_cell(row.get('fidelity'))} |"
    )
  bars = ", ".join(f"{k} {op} {b:g}" for k, (op, b) in BARS.items())
  lines.append(
    f"\nBars: {bars}. ✗ marks a figure that misses its bar. Recovery: the RMS joint error "
    "over some whole cycle within two cycles of a push below 0.2 rad; every step: each step "
    "of that cycle below it (reported, no bar). Fidelity: of the six footfall bars "
    "(`tmt_dmc/templates/fidelity.py`), those met by the worst directive of the range, "
    "unpushed."
  )
  return "\n".join(lines)


def fidelity_cell(measured):
  """'k of 6' bars met by the worst of the range (with the missed ones), or n/a."""
  if not measured:
    return "n/a"
  over = measured["worst_over_range"]["passes"] or measured["nominal"]
  if not over:
    return "fell"
  missed = [name for name, met in over.items() if not met]
  text = f"{len(over) - len(missed)} of {len(over)}"
  return text + (f" ✗ ({', '.join(missed)})" if missed else "")


def main(argv):
  del argv
  torch.set_num_threads(1)
  rows = report(
    FLAGS.templates,
    FLAGS.evaluate,
    FLAGS.episodes,
    FLAGS.seconds,
    FLAGS.push_dv,
    FLAGS.seed,
    FLAGS.from_results,
  )
  table = markdown(rows)
  print(table)
  if FLAGS.json_out:
    os.makedirs(os.path.dirname(os.path.abspath(FLAGS.json_out)), exist_ok=True)
    with open(FLAGS.json_out, "w") as handle:
      json.dump(
        {
          "templates": rows,
          "protocol": {
            "episodes": FLAGS.episodes,
            "seconds": FLAGS.seconds,
            "push_dv": FLAGS.push_dv,
            "seed": FLAGS.seed,
          },
        },
        handle,
        indent=2,
      )
    with open(os.path.splitext(FLAGS.json_out)[0] + ".md", "w") as handle:
      handle.write(table + "\n")
  if FLAGS.fidelity_md:
    measured = {name: row["fidelity"] for name, row in rows.items() if row.get("fidelity")}
    with open(FLAGS.fidelity_md, "w") as handle:
      handle.write(FIDELITY_HEAD.format(seed=FLAGS.seed) + fidelity.summary_markdown(measured))


if __name__ == "__main__":
  app.run(main)
