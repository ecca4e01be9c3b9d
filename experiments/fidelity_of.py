"""The unpushed fidelity figures of several templates side by side (shipped or candidates).

  python -m experiments.fidelity_of --templates=trot=trot,trot_c05=out/cand_trot_c05.pt \
      --json_out=experiments/results/fidelity_contact_term.json

Each entry is label=name_or_checkpoint_path; the figures are `fidelity.measure`'s, with the
defaults `templates.evaluate` uses (16 worlds per directive, 4 s after a 1 s warm-up).
"""

from absl import app, flags

from tmt_dmc import templates, utils
from tmt_dmc.templates import fidelity

FLAGS = flags.FLAGS
flags.DEFINE_list("templates", ["trot=trot"], "label=template name or checkpoint path, ...")
flags.DEFINE_integer("seed", 0, "Seed of the worlds' start phases.")
flags.DEFINE_string("json_out", None, "Where to write {label: fidelity.measure result}.")


def main(argv):
  del argv
  results = {}
  for entry in FLAGS.templates:
    label, _, source = entry.partition("=")
    if not source:
      raise app.UsageError(f"--templates: {entry!r} is not label=name_or_path")
    results[label] = fidelity.measure(templates.load(source), seed=FLAGS.seed)
    for row in results[label]["directives"]:
      lifts = row.get("metrics", {}).get("break_lift_mm")
      print(label, row["name"], row["speed"], row.get("worst", "fell"), "break lift mm", lifts)
  if FLAGS.json_out:
    utils.write_json(FLAGS.json_out, results)


if __name__ == "__main__":
  app.run(main)
