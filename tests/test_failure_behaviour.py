"""The fault and bad-input table (issue 29): what each command and API does with bad input,
broken files and faults, one case a row.

Every row asserts one outcome: a clear error naming the flag, argument or file and what
it takes, or a correct result. The command lines run in this process (`run_program`:
absl's parsing, then the program's `main`), each with tiny sizes, so that even a missed
check would end soon. The faults (a kill during population, training or a write; a
corrupted checkpoint or tensor; a diverging world) check that nothing already computed
is lost and that a resumed result equals the uninterrupted one. docs/failure_behaviour.md
summarizes the table. The flags the docs give (names, defaults) are pinned here too.
"""

import importlib
import json
import os
import sys
import zipfile

import numpy as np
import pytest
import torch
from absl import app, flags

from tmt_dmc import motions, tasks, templates, utils
from tmt_dmc.sim import BatchedQuadrupedEnv, EnvConfig
from tmt_dmc.sim.switching import SwitchingWorlds
from tmt_dmc.tasks import episodes
from tmt_dmc.templates import checkpoint
from tmt_dmc.templates.robustness import evaluate as evaluate_template
from tmt_dmc.tensor import population, storage, success
from tmt_dmc.tensor.population import PopulationConfig
from tmt_dmc.tensor.quality import quality
from tmt_dmc.tensor.transition_tensor import TransitionTensor
from tmt_dmc.unified import UnifiedController, UnifiedOptions, make_controller

FLAGS = flags.FLAGS
PAIR = ("trot", "canter")

# ---- the command lines, in this process ------------------------------------------------
#
# Each program defines its flags on absl's global FLAGS when imported, several share names
# (--seed, --out, --json_out), and those derived from typed settings belong to
# `tmt_dmc.config`, whichever program defined them: a program's flags are those its import
# added, and only one program's flags are registered at a time.

DEFINE_LATER = {"benchmarks.compare": "define_flags"}  # flags defined when run as a program
# Programs whose flags include another program's, defined by importing it: registered first.
FLAGS_OF = {"benchmarks.training": "tmt_dmc.templates.train"}
_PROGRAMS = {}  # module name -> {flag name: Flag}
_BEFORE = {}  # program flags registered before the first run (e.g. the demo's tests')


def _registered_programs():
  return {
    name: {flag.name: flag for flag in module_flags}
    for name, module_flags in FLAGS.flags_by_module_dict().items()
    if name.startswith(("tmt_dmc.", "benchmarks.", "__main__"))
  }


def _clear_program_flags():
  for flags_of in [*_PROGRAMS.values(), *_registered_programs().values()]:
    for name in flags_of:
      if name in FLAGS:
        delattr(FLAGS, name)


def program(module_name):
  """The program's module with its flags (and absl's own) alone registered. A program
  imported before (by another test module) is reloaded, so that its import's flags are
  known."""
  if not _PROGRAMS and not _BEFORE:
    _BEFORE.update(_registered_programs())
  _clear_program_flags()
  if module_name in _PROGRAMS:
    for name, flag in _PROGRAMS[module_name].items():
      FLAGS[name] = flag
    return sys.modules[module_name]
  before = set(FLAGS)
  if module_name in FLAGS_OF:
    program(FLAGS_OF[module_name])
  if module_name in sys.modules and module_name not in DEFINE_LATER:
    module = importlib.reload(sys.modules[module_name])
  else:
    module = importlib.import_module(module_name)
  if module_name in DEFINE_LATER:
    getattr(module, DEFINE_LATER[module_name])()
  _PROGRAMS[module_name] = {name: FLAGS[name] for name in set(FLAGS) - before}
  return module


def parse_program(module_name, *argv):
  module = program(module_name)
  FLAGS.unparse_flags()
  FLAGS([module_name, *argv])
  return module


def run_program(module_name, *argv):
  """`python -m module_name *argv` in this process: main's return, or its exception (a
  UsageError is what absl.app.run prints as the usage message, exit status 1)."""
  return parse_program(module_name, *argv).main([module_name])


@pytest.fixture(scope="module", autouse=True)
def _restore_flags_and_threads():
  threads = torch.get_num_threads()
  yield
  _clear_program_flags()
  FLAGS.unparse_flags()
  for flags_of in _BEFORE.values():
    for name, flag in flags_of.items():
      FLAGS[name] = flag
  torch.set_num_threads(threads)


# ---- shared inputs -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def shipped():
  return {name: templates.load(name) for name in PAIR}


@pytest.fixture(scope="module")
def tensor_tc(shipped):
  return storage.load_for(shipped)


def _flip_low_bits(path, count=16):
  """Flips the lowest bit of `count` float32 weights inside the largest array of a torch
  file (a zip whose members are stored uncompressed): the file still loads, its weights
  differ a little, as after a disk or copy error."""
  with zipfile.ZipFile(path) as archive:
    member = max(archive.infolist(), key=lambda info: info.file_size)
  data = bytearray(open(path, "rb").read())
  offset = member.header_offset
  name_length, extra_length = np.frombuffer(bytes(data[offset + 26 : offset + 30]), "<u2")
  start = offset + 30 + int(name_length) + int(extra_length)
  middle = start + (member.file_size // 2) // 4 * 4
  for k in range(count):
    data[middle + 4 * k] ^= 0x01
  open(path, "wb").write(bytes(data))


@pytest.fixture(scope="module")
def files(tmp_path_factory, shipped):
  """Paths the table's rows name: a plain file (so that "{file}/x" cannot be written),
  and broken checkpoints and tensors of every kind."""
  root = tmp_path_factory.mktemp("files")
  paths = {"root": str(root)}
  plain = root / "plain.txt"
  plain.write_text("a file, not a folder")
  paths["file"] = str(plain)
  trot = checkpoint.load(checkpoint.shipped_path("trot"))
  garbage = root / "garbage.pt"
  garbage.write_bytes(os.urandom(4096))
  paths["garbage"] = str(garbage)
  flipped = root / "flipped.pt"
  checkpoint.save(flipped, trot)
  _flip_low_bits(flipped)
  paths["flipped"] = str(flipped)
  nan = {**trot, "actor": dict(trot["actor"])}
  key = next(k for k, v in nan["actor"].items() if v.is_floating_point() and v.ndim == 2)
  nan["actor"][key] = torch.full_like(nan["actor"][key], float("nan"))
  torch.save(nan, root / "nan.pt")  # written around checkpoint.save, which refuses NaN
  paths["nan"] = str(root / "nan.pt")
  torch.save({k: v for k, v in trot.items() if k != "config"}, root / "noconfig.pt")
  paths["noconfig"] = str(root / "noconfig.pt")
  torch.save({**trot, "config": {**trot["config"], "hidden": [64, 64]}}, root / "shapes.pt")
  paths["shapes"] = str(root / "shapes.pt")
  checkpoint.save(root / "run" / "checkpoint.pt", trot)  # an earlier run in a run_dir
  paths["run"] = str(root / "run")
  # A trot and canter tensor of a 2 x 2 grid, one sample a cell, to grow (--extend).
  metadata = dict(storage.load(storage.default_path(PAIR)).metadata, num_worlds=4)
  paths["tiny"] = str(root / "tiny_tc.npz")
  storage.save(TransitionTensor.empty(PAIR, 2, 2, 1, metadata=metadata), paths["tiny"])
  return paths


def fill(argv, files, tmp_path):
  return [text.format(tmp=tmp_path, **files) for text in argv]


# ---- the command-line rows: (program, argv, what the error must say) ----------------------

TE = "tmt_dmc.templates.evaluate"
TR = "tmt_dmc.templates.train"
RC = "tmt_dmc.templates.record"
SH = "tmt_dmc.templates.ship"
TB = "tmt_dmc.tensor.build"
TX = "tmt_dmc.tensor.build --extend"  # the same program, growing a tensor
TV = "tmt_dmc.tensor.evaluate"
KE = "tmt_dmc.tasks.evaluate"
DM = "tmt_dmc.demo"
CP = "benchmarks.compare"
PT = "benchmarks.plot_tensor"
BT = "benchmarks.training"
# Tiny sizes first, so that a row whose check were missing would still end soon.
BASE = {
  TE: ["--episodes=2", "--seconds=0.5"],
  SH: [],
  TR: ["--num_worlds=4", "--steps_per_batch=4", "--minibatch=16", "--total_frames=16"]
  + ["--epochs=1", "--threads=1", "--run_dir={tmp}/run"],
  TB: [
    "--vocab=trot,canter",
    "--cells=2",
    "--repetitions=1",
    "--num_worlds=4",
    "--out={tmp}/t.npz",
  ],
  TX: ["--extend={tiny}", "--out={tmp}/grown.npz"],  # its grid and worlds are the file's
  TV: ["--vocab=trot,canter", "--trials=1", "--num_worlds=2", "--selection=random"],
  KE: ["--episodes=1", "--hole_width=0.2", "--cache_dir={tmp}/cache"],
  DM: ["--task=motions", "--play=trot", "--key_poses=1", "--cycles=1", "--width=32"]
  + ["--height=24", "--out={tmp}/demo", "--cache_dir={tmp}/cache"],
  CP: ["--quick", "--trials=1", "--strategies=value_function", "--vocab_schedule=trot+canter"]
  + ["--steady_worlds=4", "--num_worlds=4", "--noprogress", "--out={tmp}/compare"],
  PT: ["--vocab=trot,canter", "--out={tmp}/plots"],
  BT: ["--num_worlds=4", "--steps_per_batch=4", "--minibatch=16", "--epochs=1", "--threads=1"]
  + ["--seconds=1", "--limit_seconds=0.1"],
  RC: ["--worlds=1", "--seconds=0.25", "--warmup=0", "--bins=8"],
}
USAGE = [
  # templates.evaluate: every float flag finite and in range, counts >= 1 (defects 6, 13, 14)
  (TE, ["--seconds=-1"], r"--seconds must be >= 0\.025"),
  (TE, ["--seconds=nan"], r"--seconds must be a finite number"),
  (TE, ["--seconds=inf"], r"--seconds must be a finite number"),
  (TE, ["--seconds=0"], r"--seconds must be >= 0\.025"),
  (TE, ["--push_dv=nan"], r"--push_dv must be a finite number \(>= 0\)"),
  (TE, ["--push_dv=inf"], r"--push_dv must be a finite number"),
  (TE, ["--push_dv=-1"], r"--push_dv must be >= 0"),
  (TE, ["--push_interval=0"], r"--push_interval must be >= 0\.15"),
  (TE, ["--push_interval=nan"], r"--push_interval must be a finite number"),
  (TE, ["--push_interval=0.1"], r"--push_interval must be >= 0\.15"),
  (TE, ["--episodes=0"], r"--episodes must be an integer >= 1"),
  (TE, ["--episodes=-3"], r"--episodes must be an integer >= 1"),
  (TE, ["--recovered_pose_error=0"], r"--recovered_pose_error must be > 0"),
  (TE, ["--recovered_pose_error=nan"], r"--recovered_pose_error must be a finite number"),
  (TE, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (TE, ["--video_seconds=0"], r"--video_seconds must be >= 0\.025"),
  # outputs checked before the work (defect 7)
  (TE, ["--json_out={file}/x.json"], r"--json_out=.*plain\.txt/x\.json: cannot write there"),
  (TE, ["--json_out={root}"], r"--json_out=.* is a folder; expected a file path"),
  (TE, ["--video_out={file}/x.mp4"], r"--video_out=.*: cannot write there"),
  # broken checkpoints, named (defects 5, 13)
  (TE, ["--checkpoint={garbage}"], r"--checkpoint: .*garbage\.pt is not a readable"),
  (TE, ["--checkpoint={root}/missing.pt"], r"--checkpoint: no template checkpoint at .*missing"),
  (TE, ["--checkpoint={flipped}"], r"flipped\.pt: its weights hash to .* the file is corrupt"),
  (TE, ["--checkpoint={nan}"], r"nan\.pt: weights that are not finite"),
  (
    TE,
    ["--checkpoint={noconfig}"],
    r"noconfig\.pt: not a complete checkpoint, it lacks \['config'\]",
  ),
  (TE, ["--checkpoint={shapes}"], r"shapes\.pt: its weights do not fit the networks"),
  (TE, ["--checkpoint={file}"], r"unknown template .*plain\.txt.*\.pt checkpoint path"),
  # templates.train: counts, floats, and runs it must not overwrite (defects 2, 6, 8)
  (TR, ["--epochs=0"], r"--epochs must be an integer >= 1"),
  (TR, ["--checkpoint_every=0"], r"--checkpoint_every must be an integer >= 1"),
  (TR, ["--steps_per_batch=0"], r"--steps_per_batch must be an integer >= 1"),
  (TR, ["--total_frames=0"], r"--total_frames must be an integer >= 1"),
  (TR, ["--num_worlds=0"], r"--num_worlds must be an integer >= 1"),
  (TR, ["--minibatch=0"], r"--minibatch must be an integer >= 1"),
  (TR, ["--max_episode_steps=0"], r"--max_episode_steps must be an integer >= 1"),
  (TR, ["--collectors=0"], r"--collectors must be an integer >= 1"),
  (TR, ["--threads=0"], r"--threads must be an integer >= 1"),
  (TR, ["--seed=-2"], r"--seed must be an integer >= 0"),
  (TR, ["--push_dv=nan"], r"--push_dv must be a finite number \(>= 0\)"),
  (TR, ["--push_dv=-0.5"], r"--push_dv must be >= 0"),
  (TR, ["--push_interval=0"], r"--push_interval must be > 0"),
  (TR, ["--learning_rate=nan"], r"--learning_rate must be a finite number"),
  (TR, ["--learning_rate=0"], r"--learning_rate must be > 0"),
  (TR, ["--gamma=1.5"], r"--gamma must be \[0, 1\]"),
  (TR, ["--lmbda=nan"], r"--lmbda must be a finite number"),
  (TR, ["--clip_epsilon=0"], r"--clip_epsilon must be > 0"),
  (TR, ["--max_hours=0"], r"--max_hours must be > 0"),
  (TR, ["--max_hours=inf"], r"--max_hours must be a finite number"),
  (TR, ["--init_noise=nan"], r"--init_noise must be a finite number"),
  (TR, ["--init_other_motions=1.5"], r"--init_other_motions must be \[0, 1\]"),
  (TR, ["--contact_weight=nan"], r"--contact_weight must be a finite number"),
  (TR, ["--entropy_coef=-1"], r"--entropy_coef must be >= 0"),
  (TR, ["--resume", "--overwrite"], r"--resume continues .* --overwrite replaces it: not both"),
  (TR, ["--run_dir={run}"], r"--run_dir=.*run already holds a run .*--resume.*--overwrite"),
  (TR, ["--init_from={garbage}"], r"--init_from: .*garbage\.pt is not a readable"),
  (
    TR,
    ["--motion=pace", "--init_from={run}/checkpoint.pt"],
    r"--init_from: .*checkpoint\.pt is a 'trot' template, not 'pace'; pass --init_from_other",
  ),
  # templates.record: its clip path, an existing clip, a taken name, an unknown template
  (RC, ["--checkpoint=trot", "--out={tmp}/trot.txt"], r"--out must be a \.npz clip path"),
  (RC, ["--checkpoint=trot", "--out={tiny}"], r"--out .*tiny_tc\.npz exists; pass --overwrite"),
  (RC, ["--checkpoint=trot", "--out={tmp}/x.npz", "--name=canter"], r"'canter' is a registered"),
  # templates.ship: never a run of another reference, never over the package's by default
  (SH, [], r"--checkpoint and --motion are required"),
  (SH, ["--checkpoint={garbage}", "--motion=trot"], r"garbage\.pt is not a readable template"),
  (SH, ["--checkpoint={nan}", "--motion=trot"], r"nan\.pt: weights that are not finite"),
  (SH, ["--checkpoint={run}/checkpoint.pt", "--motion=gallop"], r"'gallop' is not a built-in"),
  (SH, ["--checkpoint={run}/checkpoint.pt", "--motion=canter"], r"hashing to 7115.*'canter'"),
  (SH, ["--checkpoint={run}/checkpoint.pt", "--motion=trot"], r"shipped 'trot' .*--overwrite"),
  (
    RC,
    ["--checkpoint=nosuch", "--out={tmp}/x.npz"],
    r"--checkpoint/--speeds/--speed_range: unknown",
  ),
  (RC, ["--checkpoint=trot", "--out={tmp}/x.npz", "--speeds=fast"], r"--checkpoint/--speeds"),
  (RC, ["--checkpoint=trot", "--out={tmp}/x.npz", "--speed_range=1"], r"speed_range must be two"),
  (TR, ["--init_from={nan}"], r"--init_from: .*nan\.pt: weights that are not finite"),
  (TR, ["--init_from={flipped}"], r"--init_from: .*flipped\.pt: .*the file is corrupt"),
  # tensor.build: counts, vocabulary, where it writes (defects 3, 13)
  (TB, ["--num_worlds=0"], r"--num_worlds must be an integer >= 1"),
  (TB, ["--cells=0"], r"--cells must be an integer >= 1"),
  (TB, ["--repetitions=-1"], r"--repetitions must be an integer >= 1"),
  (TB, ["--steady_speed_bins=0"], r"--steady_speed_bins must be an integer >= 1"),
  (TB, ["--steady_worlds=0"], r"--steady_worlds must be an integer >= 1"),
  (TB, ["--workers=0"], r"--workers must be an integer >= 1"),
  (TB, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (TB, ["--vocab=trot"], r"--vocab takes two or more distinct motions"),
  (TB, ["--vocab=trot,trot"], r"--vocab takes two or more distinct motions"),
  (TB, ["--vocab=trot,gallop"], r"--vocab: unknown template 'gallop': give a built-in motion"),
  (TB, ["--ship"], r"--ship writes the shipped tensor, --out another file: give one"),
  (TB, ["--out={file}/t.npz"], r"--out=.*: cannot write there"),
  # tensor.build --extend: what to add or drop, the old tensor's settings, the templates
  (TB, ["--extend={tiny}", "--add=stand"], r"--vocab builds a tensor, --extend grows one"),
  (TX, [], r"--extend needs motions to --add or to --drop"),
  (TX, ["--extend={root}/none.npz", "--add=stand"], r"--extend: no transition tensor at .*none"),
  (TX, ["--drop=jump"], r"--drop: \['jump'\] are not in .*tiny_tc\.npz \(\['trot', 'canter'\]\)"),
  (TX, ["--drop=canter"], r"the grown vocabulary takes two or more distinct motions"),
  (TX, ["--add=trot"], r"--add: \['trot'\] are in .*tiny_tc\.npz already; --drop them too"),
  (TX, ["--add=gallop"], r"--add: unknown template 'gallop'"),
  (TX, ["--add=biped_walk"], r"--add: unknown template 'biped_walk': give a built-in motion"),
  (TX, ["--add=stand", "--cells=3"], r"--cells=3: .*tiny_tc\.npz was built with 2, .*leave"),
  (TX, ["--add=stand", "--seed=5"], r"--seed=5: .*tiny_tc\.npz was built with 0"),
  (TX, ["--add=stand", "--out={tiny}"], r"--out: .*tiny_tc\.npz is the --extend file"),
  # tensor.evaluate (defects 6, 7, 8, 14)
  (TV, ["--max_wait_s=nan"], r"--max_wait_s must be a finite number \(>= 0\)"),
  (TV, ["--max_wait_s=-1"], r"--max_wait_s must be >= 0"),
  (TV, ["--max_wait_s=inf"], r"--max_wait_s must be a finite number"),
  (TV, ["--trials=0"], r"--trials must be an integer >= 1"),
  (TV, ["--trials=-1"], r"--trials must be an integer >= 1"),
  (TV, ["--num_worlds=0"], r"--num_worlds must be an integer >= 1"),
  (TV, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (TV, ["--vocab=trot"], r"--vocab takes two or more distinct motions"),
  (TV, ["--vocab=trot,gallop"], r"--vocab: unknown template 'gallop': give a built-in motion"),
  (TV, ["--speed_ramp=nan"], r"--speed_ramp must be a finite number"),
  (TV, ["--speed_ramp=0"], r"--speed_ramp must be > 0"),
  (TV, ["--route_max_s=nan"], r"--route_max_s must be a finite number"),
  (TV, ["--delta=nan"], r"--delta must be a finite number"),
  (TV, ["--delta=1"], r"--delta must be \[0, 1\)"),
  (TV, ["--value_threshold=nan"], r"--value_threshold must be a finite number"),
  (TV, ["--value_ratio=2"], r"--value_ratio must be \[0, 1\]"),
  (TV, ["--alive_threshold=1.5"], r"--alive_threshold must be \[0, 1\]"),
  (TV, ["--speed_outside=2"], r"--speed_outside must be \[0, 1\]"),
  (TV, ["--speed_bins=0"], r"--speed_bins must be an integer >= 1"),
  (TV, ["--speed_reach=-1"], r"--speed_reach must be an integer >= 0"),
  (TV, ["--steady_speed_bins=0"], r"--steady_speed_bins must be an integer >= 1"),
  (TV, ["--json_out={file}/x.json"], r"--json_out=.*: cannot write there"),
  (TV, ["--selection=quality", "--tensor={root}/none.npz"], r"no transition tensor at .*none\.npz"),
  (
    TV,
    ["--selection=verified", "--tensor={tiny}"],
    r"no verification at .*tiny_tc_verified\.npz; make it with python -m tmt_dmc\.tensor\.verify",
  ),
  (
    TV,
    ["--selection=quality", "--vocab=trot,canter,stand", "--tensor={tiny}"],
    r"holds \['trot', 'canter'\], not \['stand'\]: add them with .*--extend=.*--add=stand",
  ),
  # tasks.evaluate (defects 7, 8, 13, 14)
  (KE, ["--episodes=0"], r"--episodes must be an integer >= 1"),
  (KE, ["--episodes=-1"], r"--episodes must be an integer >= 1"),
  (KE, ["--task=goal_reach", "--episodes=0"], r"--episodes must be an integer >= 1"),
  (KE, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (KE, ["--platform_length=-1"], r"--task=hole_jump: --platform_length must be > 0"),
  (KE, ["--platform_length=nan"], r"--platform_length must be a finite number"),
  (KE, ["--hole_width=0"], r"--hole_width must be in \(0, 1\.\d+\] m"),
  (KE, ["--hole_width=nan"], r"--hole_width must be in \(0, 1\.\d+\] m .*got nan"),
  (KE, ["--hole_width=5"], r"--hole_width must be in \(0, 1\.\d+\] m .*got 5\.0"),
  (KE, ["--holes=0"], r"--holes must be an integer >= 1"),
  (
    KE,
    ["--task=goal_reach", "--distance_max=inf"],
    r"--distance_max, finite metres; got 3\.0, inf",
  ),
  (KE, ["--task=goal_reach", "--distance_min=0"], r"need 0 < --distance_min .*got 0\.0, 10"),
  (
    KE,
    ["--task=goal_reach", "--distance_min=5", "--distance_max=3"],
    r"--distance_min <= --distance_max, finite metres; got 5\.0, 3\.0",
  ),
  (KE, ["--vocab="], r"--vocab takes two or more distinct motions .*got \(\)"),
  (KE, ["--vocab=trot,gallop"], r"--vocab: unknown motions \['gallop'\]"),
  (KE, ["--json_out={file}/x.json"], r"--json_out=.*: cannot write there"),
  (KE, ["--cache_dir={file}/c"], r"--cache_dir=.*: cannot write there"),
  (KE, ["--tensor={root}/none.npz"], r"no transition tensor at .*none\.npz; build it with"),
  # demo (defects 7, 13)
  (DM, ["--play="], r"--play needs at least one motion \(a registered name or a \.npz clip\)"),
  (DM, ["--play=trot,gallop"], r"--play: unknown motions \['gallop'\]; registered: trot"),
  (DM, ["--key_poses=0"], r"--key_poses must be an integer >= 1"),
  (DM, ["--fps=0"], r"--fps must be an integer >= 1"),
  (DM, ["--width=0"], r"--width must be an integer >= 1"),
  (DM, ["--height=-1"], r"--height must be an integer >= 1"),
  (DM, ["--cycles=0"], r"--cycles must be an integer >= 1"),
  (DM, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (DM, ["--out={file}/demo"], r"--out=.*: cannot write there"),
  (DM, ["--task=hole_jump", "--json_out={file}/x.json"], r"--json_out=.*: cannot write there"),
  (DM, ["--task=hole_jump", "--cache_dir={file}/c"], r"--cache_dir=.*: cannot write there"),
  (DM, ["--task=hole_jump", "--hole_width=nan"], r"--task=hole_jump: --hole_width must be in"),
  # benchmarks.compare (defects 7, 8, 13)
  (CP, ["--trials=-1"], r"--trials must be an integer >= 1"),
  (CP, ["--trials=0"], r"--trials must be an integer >= 1"),
  (CP, ["--budget_hours=nan"], r"--budget_hours must be a finite number"),
  (CP, ["--budget_hours=0"], r"--budget_hours must be > 0"),
  (CP, ["--budget_frames=0"], r"--budget_frames must be an integer >= 1"),
  (CP, ["--num_worlds=0"], r"--num_worlds must be an integer >= 1"),
  (CP, ["--seed=-1"], r"--seed must be an integer >= 0"),
  (CP, ["--hidden=0,16"], r"--hidden must be an integer >= 1"),
  (CP, ["--out={file}/compare"], r"--out=.*: cannot write there"),
  (CP, ["--strategies=tmt,dagger"], r"unknown strategies \['dagger'\]"),
  # benchmarks.plot_tensor (defect 14)
  (PT, ["--pair=trot:trot"], r"--pair takes source:destination, two different motions"),
  (PT, ["--pair=trot:gallop"], r"--pair takes source:destination, two different motions"),
  (PT, ["--pair=trot"], r"--pair takes source:destination"),
  (PT, ["--tensor={root}/none.npz"], r"no transition tensor at .*none\.npz"),
  # benchmarks.training
  (BT, ["--modes=sync,async"], r"--modes: unknown \['async'\]"),
]


@pytest.mark.parametrize(
  "module, argv, message",
  [pytest.param(*row, id=f"{row[0].removeprefix('tmt_dmc.')} {' '.join(row[1])}") for row in USAGE],
)
def test_command_line_refuses(module, argv, message, files, tmp_path):
  argv = fill(BASE[module] + argv, files, tmp_path)
  with pytest.raises(app.UsageError, match=message):
    run_program(module.split()[0], *argv)


# ---- command lines that must give a correct result -------------------------------------


def test_tensor_build_writes_under_out_unless_shipped(monkeypatch, tmp_path):
  # Defect 3: the default --out was the package's shipped tensor, resumed into.
  monkeypatch.chdir(tmp_path)
  build = parse_program(TB, "--vocab=trot,canter")
  vocabulary, loaded, path = build.check_flags()
  assert vocabulary == PAIR and tuple(loaded) == PAIR
  assert path == os.path.join("out", "tensors", "trot_canter.npz")
  build = parse_program(TB, "--vocab=trot,canter", "--ship")
  assert build.check_flags()[2] == storage.default_path(PAIR)
  shipped_files = os.listdir(os.path.dirname(storage.default_path(PAIR)))
  assert all(name.endswith(".npz") for name in shipped_files)  # the write probe left nothing


def test_demo_play_takes_a_clip_path(files, tmp_path):
  # The open registry: --play takes a registered name or a .npz clip, as --motion and
  # --vocab do; the check before the work once took only the built-in names.
  arrays = motions.clip_arrays(motions.get("trot"))
  arrays["name"] = np.array("trot_clip")
  np.savez(tmp_path / "trot_clip.npz", **arrays)
  demo = parse_program(
    DM, *fill(BASE[DM], files, tmp_path), f"--play=trot,{tmp_path}/trot_clip.npz"
  )
  try:
    demo.check_flags()
    assert "trot_clip" in motions.names()
  finally:  # registered in the whole session: the batched env starts episodes in its motions
    if "trot_clip" in motions.names():
      motions.unregister("trot_clip")


def test_compare_writes_under_out_unless_named(monkeypatch, tmp_path):
  # Defect 3: a --quick run replaced the committed benchmarks/results/compare.
  monkeypatch.chdir(tmp_path)
  compare = parse_program(CP, "--quick")
  assert compare.settings_from_flags().out == os.path.join("out", "compare")
  assert compare.Settings().out == os.path.join("out", "compare")


def test_tensor_build_refuses_a_resume_with_other_worlds(files, tmp_path, tensor_tc):
  # Defect 4: resumed at another --num_worlds, the chunks are cut otherwise.
  partial = TransitionTensor.empty(PAIR, 2, 2, 1, metadata=dict(tensor_tc.metadata, num_worlds=8))
  storage.save(partial, tmp_path / "t.npz")
  with pytest.raises(app.UsageError, match=r"num_worlds \(--num_worlds\): the file's 8, asked 4"):
    run_program(TB, *fill(BASE[TB], files, tmp_path))


@pytest.mark.parametrize("push_dv", [0.0, 0.5])
def test_templates_evaluate_reports_no_recovery_without_pushes(push_dv, tmp_path):
  # Defect 14: recovery 1.0 over pushes that never happened (push_dv 0, or an episode
  # shorter than the first push at 2 s).
  out = tmp_path / "eval.json"
  run_program(TE, *BASE[TE], f"--push_dv={push_dv}", f"--json_out={out}")
  result = json.loads(out.read_text())
  assert result["pushes"] == 0 and result["recovery_rate"] is None
  assert result["recovery_rate_every_step"] is None
  assert result["alive_rate"] == 1.0 and result["diverged"] == 0


TRAIN_TINY = ["--motion=stand", "--num_worlds=4", "--steps_per_batch=4", "--minibatch=16"]
TRAIN_TINY += ["--epochs=1", "--threads=1", "--push_dv=0", "--max_episode_steps=20"]


def _csv_steps(run_dir, motion="stand"):
  with open(os.path.join(run_dir, motion, "scalars", "reward_per_step.csv")) as file:
    return [int(float(line.split(",")[0])) for line in file]


def test_train_overwrite_replaces_the_run_and_its_logs(tmp_path):
  # Defect 2: without --resume a run was replaced and its logs appended to.
  run_dir = str(tmp_path / "run")
  run_program(TR, *TRAIN_TINY, "--total_frames=32", f"--run_dir={run_dir}")
  first = checkpoint.load(os.path.join(run_dir, "checkpoint.pt"))
  assert first["metadata"]["samples"] == 32 and "content_hash" in first
  with pytest.raises(app.UsageError, match="already holds a run"):
    run_program(TR, *TRAIN_TINY, "--total_frames=16", f"--run_dir={run_dir}")
  assert checkpoint.load(os.path.join(run_dir, "checkpoint.pt"))["metadata"]["samples"] == 32
  run_program(TR, *TRAIN_TINY, "--total_frames=16", f"--run_dir={run_dir}", "--overwrite")
  assert checkpoint.load(os.path.join(run_dir, "checkpoint.pt"))["metadata"]["samples"] == 16
  assert _csv_steps(run_dir) == [16]


def _killed_then_resumed(run_dir, monkeypatch):
  """Trains 3 iterations with a checkpoint every 2 and is killed before the final save
  (the third iteration logged, not saved), then resumes to 4."""
  save = checkpoint.save

  def kill_at_the_end(path, payload):
    if payload["iteration"] == 3:
      raise KeyboardInterrupt
    save(path, payload)

  common = [*TRAIN_TINY, "--checkpoint_every=2", f"--run_dir={run_dir}"]
  with monkeypatch.context() as patch:
    patch.setattr(checkpoint, "save", kill_at_the_end)
    with pytest.raises(KeyboardInterrupt):
      run_program(TR, *common, "--total_frames=48")
  assert _csv_steps(run_dir) == [16, 32, 48]  # logged, never saved
  assert checkpoint.load(os.path.join(run_dir, "checkpoint.pt"))["iteration"] == 2
  run_program(TR, *common, "--total_frames=64", "--resume")
  return checkpoint.load(os.path.join(run_dir, "checkpoint.pt"))


def test_train_resumed_after_a_kill_logs_each_step_once_and_replays(tmp_path, monkeypatch):
  # Defect 14: the steps logged after the last checkpoint were logged again on --resume.
  # A kill loses at most --checkpoint_every iterations, and the same kill and resume
  # replays bit for bit.
  first = _killed_then_resumed(str(tmp_path / "a"), monkeypatch)
  assert _csv_steps(str(tmp_path / "a")) == [16, 32, 48, 64]
  assert first["metadata"]["samples"] == 64 and first["iteration"] == 4
  second = _killed_then_resumed(str(tmp_path / "b"), monkeypatch)
  assert checkpoint.content_hash(second) == checkpoint.content_hash(first)


# ---- the command lines' flags ---------------------------------------------------------

# The command lines' flags, as the README and the docs use them: names, types, defaults.
PINNED = {
  "tmt_dmc.templates.train": {
    "motion": "trot",
    "num_worlds": 256,
    "steps_per_batch": 32,
    "total_frames": 20000000,
    "max_hours": 0.75,
    "epochs": 4,
    "minibatch": 2048,
    "learning_rate": 3e-4,
    "gamma": 0.97,
    "lmbda": 0.95,
    "clip_epsilon": 0.2,
    "entropy_coef": 0.0,
    "push_dv": 0.5,
    "push_interval": 2.0,
    "max_episode_steps": 400,
    "init_other_motions": 0.2,
    "init_noise": 0.03,
    "contact_weight": 0.0,
    "slip_weight": 0.0,
    "smooth_weight": 0.0,
    "cycle_speed_weight": 0.0,
    "cycle_turn_weight": 0.0,
    "cycle_speed_grace": 0.0,
    "init_other_speeds": False,
    "init_from_states": 0.0,
    "init_state_sources": None,
    "directive_edges": 0.0,
    "overlap": False,
    "threads": None,
    "seed": 0,
    "checkpoint_every": 10,
    "resume": False,
    "backend": "local",
    "collectors": 2,
    "address": None,
    "ray_collectors": 2,
    "init_from": None,
    "init_from_other_motion": False,
    "ship": False,
    "run_dir": None,
  },
  "tmt_dmc.templates.ship": {"checkpoint": None, "motion": None, "overwrite": False},
  "tmt_dmc.templates.record": {
    "checkpoint": None,
    "out": None,
    "name": None,
    "speeds": None,
    "speed_range": None,
    "worlds": 32,
    "seconds": 4.0,
    "warmup": 1.0,
    "bins": 120,
    "smoothing": 1.0,
    "seed": 0,
    "overwrite": False,
    "shared_footfalls": False,
  },
  "tmt_dmc.tensor.build": {
    "vocab": ["trot", "canter", "jump"],
    "out": None,
    "cells": 24,
    "repetitions": 4,
    "seed": 0,
    "num_worlds": 256,
    "threads": None,
    "workers": None,
    "steady_speed_bins": 4,
    "steady_worlds": 64,
    "source_jitter": False,
    "resume": True,
    "backend": "local",
    "address": None,
  },
  "tmt_dmc.tensor.evaluate": {
    "selection": "quality",
    "max_wait_s": 2.0,
    "preferences": None,
    "route": False,
    "route_max_s": None,
    "route_reliability": None,
    "speed_ramp": None,
    "delta": None,
    "nearest_phase": False,
    "speed_bins": None,
    "speed_reach": 0,
    "speed_outside": 0.0,
    "value_threshold": None,
    "seed": 0,
    "trials": 200,
    "num_worlds": 256,
  },
}


def test_the_programs_keep_their_flags():
  # In this process, as the rows above: each program's flags alone registered in turn.
  for module, pinned in PINNED.items():
    program(module)
    assert {name: FLAGS[name].default for name in pinned} == pinned, module


# ---- the API rows: (id, call, error message or None for a correct result) ---------------


class Inputs:
  """What the API rows use, built once for the module."""

  def __init__(self, shipped, tensor, files):
    self.shipped, self.tensor, self.files = shipped, tensor, files
    self.worlds = SwitchingWorlds(PAIR, 2, seed=0)


@pytest.fixture(scope="module")
def inputs(shipped, tensor_tc, files):
  made = Inputs(shipped, tensor_tc, files)
  yield made
  made.worlds.close()


NAN = float("nan")
API = []


def api_row(name, message=None, error=ValueError):
  def register(function):
    API.append(pytest.param(function, message, error, id=name))
    return function

  return register


def refuse(name, message, call, error=ValueError):
  api_row(name, message, error)(call)


# UnifiedController: options checked at construction, requests at the request (6, 10)
refuse(
  "unified max_wait_s=nan",
  r"max_wait_s must be a finite number",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(max_wait_s=NAN)),
)
refuse(
  "unified max_wait_s=-5",
  r"max_wait_s must be >= 0",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(max_wait_s=-5)),
)
refuse(
  "unified max_wait_s=inf",
  r"max_wait_s must be a finite number",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(max_wait_s=float("inf"))),
)
refuse(
  "unified value_threshold=nan",
  r"value_threshold must be a finite number",
  lambda c: UnifiedController(
    c.shipped, options=UnifiedOptions(selection="value", value_threshold=NAN)
  ),
)
refuse(
  "unified value_ratio=nan",
  r"value_ratio must be a finite number",
  lambda c: UnifiedController(
    c.shipped, options=UnifiedOptions(selection="value", value_ratio=NAN)
  ),
)
refuse(
  "unified alive_threshold=2",
  r"alive_threshold must be \[0, 1\]",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(alive_threshold=2.0)),
)
refuse(
  "unified tables of another alpha",
  r"tables were computed with alpha='mean'.*options ask for alpha='sum'",
  lambda c: UnifiedController(
    c.shipped, tables=quality(c.tensor), options=UnifiedOptions(alpha="sum")
  ),
)
refuse(
  "unified speed_outside=nan",
  r"speed_outside must be a finite number",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(speed_outside=NAN)),
)
refuse(
  "unified speed_reach=-1",
  r"speed_reach must be an integer >= 0",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(speed_reach=-1)),
)
refuse(
  "unified speed_ramp=nan",
  r"speed_ramp is in m/s per second",
  lambda c: UnifiedController(c.shipped, c.tensor, UnifiedOptions(speed_ramp=NAN)),
)
refuse(
  "unified templates under each other's names",
  r"keyed by their own motion: 'trot' holds the 'canter' template",
  lambda c: UnifiedController({"trot": c.shipped["canter"], "canter": c.shipped["trot"]}, c.tensor),
)
refuse(
  "unified tensor not covering a template",
  r"the tensor covers \['trot', 'canter'\], not the templates \['jump'\]",
  lambda c: UnifiedController({**c.shipped, "jump": templates.load("jump")}, c.tensor),
)


def _requested(c, *args, **kwargs):
  controller = UnifiedController(c.shipped, c.tensor)
  c.worlds.reset_to_reference([0, 1], [0, 1], 0.0)
  controller.request(c.worlds, [0], *args, **kwargs)
  return controller


refuse(
  "unified request directive nan",
  r"directive is .* two finite numbers",
  lambda c: _requested(c, "canter", directive=[NAN, 0.0]),
)
refuse(
  "unified request directive of 3",
  r"directive is .* two finite numbers",
  lambda c: _requested(c, "canter", directive=[1.0, 0.0, 2.0]),
)
refuse(
  "unified request omega_range nan",
  r"omega_range is \(low, high\)",
  lambda c: _requested(c, "canter", omega_range=(NAN, 0.5)),
)
refuse("unified request unknown motion", r"unknown motion 'sit'", lambda c: _requested(c, "sit"))


@api_row("unified runner motion without a template", r"the runner's motion 'jump' has no template")
def _runner_without_template(c):
  controller = UnifiedController(c.shipped, options=UnifiedOptions(selection="random"))
  worlds = SwitchingWorlds(("trot", "canter", "jump"), 1, seed=0)
  try:
    worlds.reset_to_reference([0], [2], 0.0)
    controller.act(worlds)
  finally:
    worlds.close()


@api_row("unified switch to a motion without a template", r"'jump' has no template")
def _switch_without_template(c):
  # Planning needs no template (a request may be only planned); acting for one does.
  controller = UnifiedController(c.shipped, options=UnifiedOptions(selection="random"))
  worlds = SwitchingWorlds(("trot", "canter", "jump"), 1, seed=0)
  try:
    worlds.reset_to_reference([0], [0], 0.0)
    controller.request(worlds, [0], "jump")
    controller.act(worlds)
  finally:
    worlds.close()


@api_row("unified plain request plans a switch")
def _plain_request(c):
  controller = _requested(c, "canter", directive=[1.5, 0.0], omega_range=(0.25, 0.75))
  pending = controller.status(c.worlds, 0)["pending"]
  assert pending["destination"] == "canter" and 0.25 <= pending["destination_phase"] <= 0.75


# SwitchingWorlds: ids inside the vocabulary (defect 9)
refuse(
  "worlds of no motion",
  r"needs a vocabulary of at least one motion",
  lambda c: SwitchingWorlds((), 2),
)
refuse(
  "worlds num_worlds=0", r"num_worlds must be an integer >= 1", lambda c: SwitchingWorlds(PAIR, 0)
)
refuse(
  "worlds reset motion 7",
  r"motion ids must be integers in 0\.\.1 .*got \[7\]",
  lambda c: c.worlds.reset_to_reference([0], [7], 0.0),
)
refuse(
  "worlds reset motion -1",
  r"motion ids must be integers in 0\.\.1 .*got \[-1\]",
  lambda c: c.worlds.reset_to_reference([0], [-1], 0.0),
)
refuse(
  "worlds reset motion 1.5",
  r"motion ids must be integers",
  lambda c: c.worlds.reset_to_reference([0], [1.5], 0.0),
)
refuse(
  "worlds reset world 5",
  r"worlds must be integers in 0\.\.1 .*got \[5\]",
  lambda c: c.worlds.reset_to_reference([5], [0], 0.0),
)
refuse(
  "worlds reset directive nan",
  r"directive must be finite",
  lambda c: c.worlds.reset_to_reference([0], [0], 0.0, [NAN, 0.0]),
)
refuse(
  "worlds reset noise nan",
  r"noise must be a finite number",
  lambda c: c.worlds.reset_to_reference([0], [0], 0.0, noise=NAN),
)
refuse(
  "worlds reset phase 1",
  r"phase must be finite and in \[0, 1\)",
  lambda c: c.worlds.reset_to_reference([0], [0], 1.0),
)
refuse(
  "worlds switch motion 7",
  r"motion ids must be integers in 0\.\.1 .*got \[7\]",
  lambda c: c.worlds.switch([0], 7, 0.0),
)
refuse(
  "worlds switch motion -1",
  r"motion ids must be integers in 0\.\.1 .*got \[-1\]",
  lambda c: c.worlds.switch([0], -1, 0.0),
)
refuse(
  "worlds switch directive inf",
  r"directive must be finite",
  lambda c: c.worlds.switch([0], 1, 0.0, [[np.inf, 0.0]]),
)


@api_row("worlds reset then switch keeps the ids")
def _worlds_ids(c):
  c.worlds.reset_to_reference([0, 1], [1, 0], [0.2, 0.4])
  c.worlds.switch([1], 1, 0.5)
  assert c.worlds.active.tolist() == [1, 1] and c.worlds.phase.tolist() == [0.2, 0.5]


# The batched training env: finite pushes and noise (defect 6)
refuse(
  "env push_dv=nan",
  r"push_dv must be a finite number",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(push_dv=NAN)),
)
refuse(
  "env push_interval=0",
  r"push_interval must be > 0",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(push_dv=0.5, push_interval=0)),
)
refuse(
  "env init_noise=nan",
  r"init_noise must be a finite number",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(init_noise=NAN)),
)
refuse(
  "env max_episode_steps=0",
  r"max_episode_steps must be an integer >= 1",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(max_episode_steps=0)),
)
refuse(
  "env action_scale=0",
  r"action_scale must be > 0",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(action_scale=0.0)),
)
refuse(
  "env cycle_speed_grace=nan",
  r"cycle_speed_grace must be a finite number",
  lambda c: BatchedQuadrupedEnv(2, config=EnvConfig(cycle_speed_grace=NAN)),
)

# The tasks (defects 13, 14)

refuse(
  "hole_jump holes=1.5",
  r"holes must be an integer >= 1; got 1\.5",
  lambda c: tasks.load("hole_jump", random_state=0, holes=1.5),
)
refuse(
  "hole_jump holes=0",
  r"holes must be an integer >= 1",
  lambda c: tasks.load("hole_jump", random_state=0, holes=0),
)
refuse(
  "hole_jump platform_length=-1",
  r"platform_length must be > 0",
  lambda c: tasks.load("hole_jump", random_state=0, platform_length=-1),
)
refuse(
  "hole_jump run_up=nan",
  r"run_up must be a finite number",
  lambda c: tasks.load("hole_jump", random_state=0, run_up=NAN),
)
refuse(
  "hole_jump hole_width=nan",
  r"hole_width must be in \(0",
  lambda c: tasks.load("hole_jump", random_state=0, hole_width=NAN),
)
refuse(
  "goal_reach distance_max=inf",
  r"need 0 < distance_min <= distance_max, finite metres",
  lambda c: tasks.load("goal_reach", random_state=0, distance_max=float("inf")),
)
refuse(
  "goal_reach distance_min=nan",
  r"need 0 < distance_min <= distance_max",
  lambda c: tasks.load("goal_reach", random_state=0, distance_min=NAN),
)
refuse(
  "goal_reach radius=0",
  r"radius must be > 0",
  lambda c: tasks.load("goal_reach", random_state=0, radius=0.0),
)
refuse(
  "evaluate_task episodes=0",
  r"episodes must be an integer >= 1",
  lambda c: episodes.evaluate_task(None, "goal_reach", 0, 0),
)
refuse(
  "evaluate_task seed=-1",
  r"seed must be an integer >= 0",
  lambda c: episodes.evaluate_task(None, "hole_jump", 1, -1),
)


@api_row("hole_jump holes=2 lays two holes")
def _two_holes(c):
  env = tasks.load("hole_jump", random_state=0, holes=2, hole_width=0.4)
  assert len(env.task.arena.holes) == 2
  env.close()


# templates.evaluation: the protocol's arguments (defects 6, 13)
refuse(
  "evaluate push_dv=nan",
  r"push_dv must be a finite number",
  lambda c: evaluate_template(c.shipped["trot"], 2, seconds=0.5, push_dv=NAN),
)
refuse(
  "evaluate seconds=0",
  r"seconds must be >= 0\.025",
  lambda c: evaluate_template(c.shipped["trot"], 2, seconds=0.0),
)
refuse(
  "evaluate push_interval=0.05",
  r"push_interval must be >= 0\.15",
  lambda c: evaluate_template(c.shipped["trot"], 2, seconds=0.5, push_interval=0.05),
)
refuse(
  "evaluate episodes=0",
  r"episodes must be an integer >= 1",
  lambda c: evaluate_template(c.shipped["trot"], 0, seconds=0.5),
)
refuse(
  "evaluate recovered_pose_error=-1",
  r"recovered_pose_error must be > 0",
  lambda c: evaluate_template(c.shipped["trot"], 2, seconds=0.5, recovered_pose_error=-1),
)


class Diverging:
  """A template whose actions turn NaN for `worlds` from control step `after` on: their
  physics blows up, which the batched env detects and resets."""

  def __init__(self, template, worlds, after):
    self.template, self.worlds, self.after, self.calls = template, worlds, after, 0

  def __getattr__(self, name):
    return getattr(self.template, name)

  def act(self, observation, deterministic=True):
    action = self.template.act(observation, deterministic)
    self.calls += 1
    if self.calls > self.after:
      action = action.copy()
      action[self.worlds] = np.nan
    return action


@api_row("evaluate counts a diverged world as failed")
def _diverged_counts(c):
  # Defect 1: the env resets a diverged world and only `truncated` says so; it counted alive.
  result = evaluate_template(Diverging(c.shipped["trot"], [0], 3), 2, seconds=0.5, progress=False)
  assert result["alive_rate"] == 0.5 and result["diverged"] == 1
  assert result["fall_causes"] == {"diverged": 1}


@api_row("evaluate counts a 5000 m/s push's divergence as failed")
def _huge_push(c):
  result = evaluate_template(c.shipped["trot"], 2, seconds=2.2, push_dv=5000.0, progress=False)
  assert result["alive_rate"] == 0.0 and result["diverged"] == 2


@api_row("evaluate without divergence is alive")
def _no_divergence(c):
  result = evaluate_template(c.shipped["trot"], 2, seconds=0.5, progress=False)
  assert result["alive_rate"] == 1.0 and result["diverged"] == 0 and result["fall_causes"] == {}


class DivergingController:
  """A unified controller whose world 0 acts NaN once the request has been made."""

  def __init__(self, controller):
    self.controller = controller

  def __getattr__(self, name):
    return getattr(self.controller, name)

  def act(self, runner):
    action = self.controller.act(runner)
    if self.controller.switches or self.controller.pending:
      action[0] = np.nan
    return action


@api_row("transition success counts a diverged world as failed")
def _transition_divergence(c):
  controller = DivergingController(
    UnifiedController(c.shipped, options=UnifiedOptions(selection="random", seed=0))
  )
  pairs = success.evaluate_pairs(
    controller,
    PAIR,
    trials=1,
    num_worlds=2,
    warmup_s=0.25,
    settle_s=0.5,
    hold_s=0.25,
    progress=False,
    steady=c.tensor.metadata["steady_state"],
  )
  diverged = pairs["trot:canter"]
  assert diverged["success_rate"] == 0.0 and diverged["failures"]["fell"] == 1


# Checkpoints: integrity on load, never NaN (defects 5, 13)
refuse(
  "checkpoint flipped bits",
  r"flipped\.pt: its weights hash to .* the file is corrupt",
  lambda c: checkpoint.load(c.files["flipped"]),
)
refuse(
  "checkpoint nan weights",
  r"nan\.pt: weights that are not finite .*actor",
  lambda c: checkpoint.load(c.files["nan"]),
)
refuse(
  "checkpoint nan weights via templates.load",
  r"nan\.pt: weights that are not finite",
  lambda c: templates.load(c.files["nan"]),
)
refuse(
  "checkpoint without config",
  r"noconfig\.pt: not a complete checkpoint, it lacks \['config'\]",
  lambda c: templates.load(c.files["noconfig"]),
)
refuse(
  "checkpoint of other shapes",
  r"shapes\.pt: its weights do not fit the networks",
  lambda c: templates.load(c.files["shapes"]),
)
refuse(
  "checkpoint garbage",
  r"garbage\.pt is not a readable template checkpoint",
  lambda c: checkpoint.load(c.files["garbage"]),
)
refuse(
  "checkpoint missing",
  r"no template checkpoint at .*absent\.pt",
  lambda c: checkpoint.load(os.path.join(c.files["root"], "absent.pt")),
  FileNotFoundError,
)


@api_row("checkpoint edited after save", r"the file is corrupt")
def _edited(c):
  path = os.path.join(c.files["root"], "edited.pt")
  payload = torch.load(c.files["flipped"], weights_only=False)
  payload["critic"] = {
    k: v + 1e-3 if v.is_floating_point() else v for k, v in payload["critic"].items()
  }
  torch.save(payload, path)
  checkpoint.load(path)


@api_row("checkpoint truncated", r"truncated\.pt is not a readable template checkpoint")
def _truncated(c):
  path = os.path.join(c.files["root"], "truncated.pt")
  data = open(checkpoint.shipped_path("trot"), "rb").read()
  open(path, "wb").write(data[: len(data) // 2])
  checkpoint.load(path)


@api_row("checkpoint of a list", r"expected a checkpoint of format")
def _a_list(c):
  path = os.path.join(c.files["root"], "list.pt")
  torch.save([1, 2, 3], path)
  checkpoint.load(path)


@api_row("checkpoint save refuses nan and keeps the file", r"weights that are not finite")
def _save_nan(c):
  path = os.path.join(c.files["root"], "kept.pt")
  good = checkpoint.load(checkpoint.shipped_path("trot"))
  checkpoint.save(path, good)
  bad = torch.load(c.files["nan"], weights_only=False)
  try:
    checkpoint.save(path, bad)
  finally:
    assert checkpoint.content_hash(checkpoint.load(path)) == checkpoint.content_hash(good)


@api_row("checkpoint save stores its content hash")
def _stored_hash(c):
  path = os.path.join(c.files["root"], "hashed.pt")
  payload = checkpoint.load(checkpoint.shipped_path("canter"))
  checkpoint.save(path, payload)
  stored = checkpoint.load(path)
  assert stored["content_hash"] == checkpoint.content_hash(payload)
  assert templates.load(path).content_hash == c.shipped["canter"].content_hash


# Tensor files: the header's vocabulary against the data (defect 12)


def _rewrite_header(source, target, **changes):
  with np.load(source) as archive:
    arrays = {key: archive[key] for key in archive.files}
  header = json.loads(str(arrays["header"][()]))
  header.update(changes)
  arrays["header"] = np.array(json.dumps(header))
  np.savez(target, **arrays)
  return header


def _small_tensor(c, path):
  tensor = TransitionTensor.empty(PAIR, 2, 2, 1, metadata=dict(c.tensor.metadata))
  tensor.set_samples("trot", "canter", 0, 1, 0, alive=True, duration=0.5, effort=1.0, accuracy=0.9)
  storage.save(tensor, path)
  return tensor


@api_row("tensor header naming an unknown motion", r"names \['gallop'\], which are not motions")
def _unknown_motion(c):
  path = os.path.join(c.files["root"], "unknown.npz")
  _small_tensor(c, path)
  _rewrite_header(path, path, vocabulary=["trot", "gallop"])
  storage.load(path)


@api_row(
  "tensor vocabulary order swapped", r"order \['canter', 'trot'\] does not match its template"
)
def _swapped(c):
  path = os.path.join(c.files["root"], "swapped.npz")
  _small_tensor(c, path)
  _rewrite_header(path, path, vocabulary=["canter", "trot"])
  storage.load(path, expected_templates=storage.template_hashes(c.shipped))


@api_row(
  "tensor vocabulary order swapped, no templates given",
  r"position 0 is 'canter' but holds the samples of 'trot'",
)
def _swapped_alone(c):
  path = os.path.join(c.files["root"], "swapped_alone.npz")
  _small_tensor(c, path)
  _rewrite_header(path, path, vocabulary=["canter", "trot"])
  storage.load(path)


@api_row(
  "tensor stale template names the rebuild at its path",
  r"canter \(tensor built with .*--out=.*stale\.npz --noresume",
)
def _stale(c):
  path = os.path.join(c.files["root"], "stale.npz")
  _small_tensor(c, path)
  storage.load(
    path, expected_templates={"trot": c.shipped["trot"].content_hash, "canter": "0" * 16}
  )


@api_row("tensor truncated", r"trunc\.npz: not readable")
def _tensor_truncated(c):
  path = os.path.join(c.files["root"], "trunc.npz")
  data = open(storage.default_path(PAIR), "rb").read()
  open(path, "wb").write(data[: len(data) // 3])
  storage.load(path)


@api_row("tensor round trip keeps its order")
def _round_trip(c):
  path = os.path.join(c.files["root"], "round.npz")
  tensor = _small_tensor(c, path)
  loaded = storage.load(path, expected_templates=storage.template_hashes(c.shipped))
  assert loaded.vocabulary == PAIR and loaded.fingerprint() == tensor.fingerprint()


@api_row("shipped tensor's build advice names --ship")
def _ship_advice(c):
  assert storage.rebuild_command(PAIR).endswith("--vocab=trot,canter --ship")
  assert storage.rebuild_command(PAIR, "x.npz", fresh=True).endswith("--out=x.npz --noresume")


# Resuming a population with other settings (defect 4)


def _resume(c, metadata_changes=(), drop=(), **asked):
  metadata = {k: v for k, v in c.tensor.metadata.items() if k not in drop}
  tensor = TransitionTensor.empty(PAIR, 2, 2, 1, metadata={**metadata, **dict(metadata_changes)})
  settings = dict(grid=(2, 2, 1), seed=0, source_jitter=False, num_worlds=256)
  settings.update(warmup_s=1.0, horizon_s=5.0, steady_speed_bins=4, steady_worlds=64)
  population.check_resume(tensor, "t.npz", **{**settings, **asked})


refuse(
  "resume num_worlds 256 -> 16",
  r"num_worlds \(--num_worlds\): the file's 256, asked 16",
  lambda c: _resume(c, num_worlds=16),
)
refuse(
  "resume seed 0 -> 1", r"seed \(--seed\): the file's 0, asked 1", lambda c: _resume(c, seed=1)
)
refuse(
  "resume grid",
  r"grid \(--cells/--repetitions\): the file's \(2, 2, 1\), asked \(3, 3, 1\)",
  lambda c: _resume(c, grid=(3, 3, 1)),
)
refuse(
  "resume source_jitter",
  r"source_jitter \(--source_jitter\)",
  lambda c: _resume(c, source_jitter=True),
)
refuse(
  "resume steady_speed_bins 4 -> 2",
  r"steady_speed_bins \(--steady_speed_bins\): the file's 4, asked 2",
  lambda c: _resume(c, steady_speed_bins=2),
)
refuse(
  "resume steady_worlds 64 -> 8",
  r"steady_worlds \(--steady_worlds\): the file's 64, asked 8",
  lambda c: _resume(c, steady_worlds=8),
)
refuse(
  "resume steady_worlds 64 -> 8, from a file that predates recording it",
  r"steady_worlds \(--steady_worlds\): the file's 64 \(not recorded: the default when it "
  r"was built\), asked 8",
  lambda c: _resume(c, drop=("steady_worlds",), steady_worlds=8),
)
refuse(
  "resume horizon_s", r"horizon_s: the file's 5\.0, asked 2\.0", lambda c: _resume(c, horizon_s=2.0)
)
refuse(
  "resume unrecorded num_worlds",
  r"the file's 256 \(not recorded: the default when it was built\), asked 8",
  lambda c: _resume(c, drop=("num_worlds",), num_worlds=8),
)
api_row("resume unrecorded num_worlds at the default")(lambda c: _resume(c, drop=("num_worlds",)))
api_row("resume with the same settings")(lambda c: _resume(c))


@api_row(
  "populate refuses a resume with other worlds",
  r"cannot resume with other settings",
)
def _populate_refuses(c):
  path = os.path.join(c.files["root"], "partial.npz")
  storage.save(
    TransitionTensor.empty(PAIR, 2, 2, 1, metadata=dict(c.tensor.metadata, num_worlds=8)), path
  )
  grid = dict(source_cells=2, destination_cells=2, repetitions=1)
  population.populate(c.shipped, PAIR, PopulationConfig(**grid, num_worlds=4, progress=False), path)


# Small helpers every boundary uses
refuse(
  "check_finite nan",
  r"x must be a finite number \(\[0, 1\]\); got nan",
  lambda c: utils.check_finite("x", NAN, 0.0, 1.0),
)
refuse("check_finite string", r"x must be a finite number", lambda c: utils.check_finite("x", "1"))
refuse("check_finite bool", r"x must be a finite number", lambda c: utils.check_finite("x", True))
refuse(
  "check_count float", r"n must be an integer >= 1; got 2\.0", lambda c: utils.check_count("n", 2.0)
)
refuse(
  "check_writable a folder as a file",
  r"f=.* is a folder",
  lambda c: utils.check_writable(c.files["root"], "f"),
)


@api_row("check_finite and check_count return the value")
def _checked_values(c):
  assert utils.check_finite("x", np.float32(0.5), 0.0, 1.0) == 0.5
  assert utils.check_finite("x", None, none=True) is None
  assert utils.check_count("n", np.int64(3)) == 3


@pytest.mark.parametrize("case, message, error", API)
def test_api(case, message, error, inputs):
  if message is None:
    case(inputs)
  else:
    with pytest.raises(error, match=message):
      case(inputs)


# ---- shipped files: they load as they are -----------------------------------------------

SHIPPED_MOTIONS = ("trot", "canter", "jump", "pace", "stand", "sit")


@pytest.fixture(scope="module")
def all_templates():
  return {name: templates.load(name) for name in SHIPPED_MOTIONS}


@pytest.mark.parametrize("motion", SHIPPED_MOTIONS)
def test_shipped_checkpoint_is_the_shipped_tensor_s_and_loads_without_a_stored_hash(
  motion, all_templates, tmp_path
):
  # The shipped tensors recorded the weights they were built with.
  recorded = storage.load(storage.default_path(SHIPPED_MOTIONS)).metadata["templates"]
  assert all_templates[motion].content_hash == recorded[motion]
  # A checkpoint written before hashes were stored loads on the finiteness check alone.
  payload = checkpoint.load(checkpoint.shipped_path(motion))
  older = tmp_path / f"{motion}.pt"
  torch.save({k: v for k, v in payload.items() if k != "content_hash"}, older)
  assert checkpoint.content_hash(checkpoint.load(older)) == recorded[motion]


@pytest.mark.parametrize(
  "vocabulary",
  [PAIR, ("trot", "canter", "jump"), SHIPPED_MOTIONS, ("trot", "canter", "stand", "sit")],
)
def test_shipped_tensor_loads_and_resumes_with_the_build_defaults(vocabulary, all_templates):
  tensor = storage.load_for({name: all_templates[name] for name in vocabulary})
  cells = 24 if len(vocabulary) <= 3 else 12
  population.check_resume(
    tensor,
    storage.default_path(vocabulary),
    grid=(cells, cells, 4),
    seed=0,
    source_jitter=False,
    num_worlds=256,
    warmup_s=1.0,
    horizon_s=5.0,
    steady_speed_bins=4,
    steady_worlds=64,
  )


# ---- faults -------------------------------------------------------------------------------


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_respect_the_umask(mask, mode, tmp_path):
  # Defect 11: mkstemp's 0600 reached every file written through the atomic writer.
  previous = os.umask(mask)
  try:
    utils.write_json(tmp_path / "a.json", {"a": 1})
    with utils.atomic_path(tmp_path / "b.png") as temporary:
      open(temporary, "wb").write(b"png")
  finally:
    os.umask(previous)
  assert os.stat(tmp_path / "a.json").st_mode & 0o777 == mode
  assert os.stat(tmp_path / "b.png").st_mode & 0o777 == mode


def test_a_kill_during_a_write_keeps_the_old_file(tmp_path, monkeypatch):
  path = tmp_path / "result.json"
  utils.write_json(path, {"complete": True})

  def killed(*args, **kwargs):
    raise KeyboardInterrupt

  monkeypatch.setattr(json, "dump", killed)
  with pytest.raises(KeyboardInterrupt):
    utils.write_json(path, {"complete": False})
  assert json.loads(path.read_text()) == {"complete": True}
  assert os.listdir(tmp_path) == ["result.json"]


def _populate(shipped, path=None):
  config = PopulationConfig(
    source_cells=2,
    destination_cells=2,
    repetitions=1,
    seed=0,
    num_worlds=4,
    steady_worlds=8,
    warmup_s=0.25,
    horizon_s=0.5,
    progress=False,
    workers=1,
  )
  return population.populate(shipped, PAIR, config, path)


def test_a_kill_during_population_loses_nothing_and_resumes_bit_exact(
  shipped, tmp_path, monkeypatch
):
  whole = _populate(shipped)
  path = str(tmp_path / "tensor.npz")
  save, saves = storage.save, []

  def killed_on_the_second(tensor, target):
    saves.append(target)
    if len(saves) == 2:
      raise KeyboardInterrupt
    save(tensor, target)

  with monkeypatch.context() as patch:
    patch.setattr(storage, "save", killed_on_the_second)
    with pytest.raises(KeyboardInterrupt):
      _populate(shipped, path)
  partial = storage.load(path)
  assert 0 < partial.filled.sum() < whole.filled.sum()  # the first chunk kept
  assert partial.metadata["num_worlds"] == 4 and partial.metadata["steady_speed_bins"] == 4
  resumed = _populate(shipped, path)
  assert resumed.fingerprint() == whole.fingerprint()
  assert storage.load(path).fingerprint() == whole.fingerprint()


def test_one_diverging_world_leaves_the_others_alone():
  actions = np.zeros((3, 12), dtype=np.float32)
  runs = []
  for poison in (False, True):
    env = BatchedQuadrupedEnv(3, seed=0, num_threads=1)
    td = env.reset()
    for step in range(6):
      td["action"] = torch.from_numpy(actions.copy())
      if poison and step == 2:
        td["action"][0] = float("nan")
      td = env.step(td)["next"]
      if poison and step == 2:
        assert env.diverged.tolist() == [True, False, False] and td["truncated"][0]
    runs.append((env.physics.qpos.copy(), env.divergence_count))
    env.close()
  np.testing.assert_array_equal(runs[0][0][1:], runs[1][0][1:])
  assert runs[0][1] == 0 and runs[1][1] == 1


def test_a_diverging_task_episode_is_a_failure_and_the_evaluation_goes_on(monkeypatch):
  # Defect 1 for the tasks: a PhysicsError ended the whole evaluation.
  from dm_control.rl.control import PhysicsError

  from tmt_dmc.tasks import planners

  played = []

  def episode(env, controller, planner):
    played.append(env.task.target.tolist())
    if len(played) == 1:
      raise PhysicsError("Physics state is invalid. Warning(s) raised: mjWARN_BADQACC")
    return {"metrics": {"success": True, "fallen": False, "time_s": 1.0, "transitions": []}}

  monkeypatch.setattr(planners, "run_episode", episode)
  controller = make_controller(tasks.get("goal_reach").vocabulary)
  result = episodes.evaluate_task(controller, "goal_reach", 2, 0, progress=False)
  assert len(played) == 2 and result["success_rate"] == 0.5 and result["diverged"] == 1
  assert "mjWARN_BADQACC" in result["episodes_detail"][0]["diverged"]
