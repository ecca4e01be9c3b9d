#!/usr/bin/env bash
# Reruns every shipped figure that depends on the jump template, after a new
# tmt_dmc/templates/checkpoints/jump.pt: the T+C+J and six-motion tensors, the template,
# tensor, task and Table 1 figures. About 45 minutes on 2 cores; Table 1 reads
# wall-clock training hours, so leave the machine otherwise idle while it runs.
#
#   bash benchmarks/rerun_after_jump.sh            # everything
#   bash benchmarks/rerun_after_jump.sh templates  # one stage: templates tensor tasks compare
#
# Each command's output goes to a .txt beside its JSON, headed by the command and commit.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1 MUJOCO_GL="${MUJOCO_GL:-osmesa}"
R=benchmarks/results
STAGES="${*:-templates tensor tasks compare}"
HEAD="# $(date -u +%F) commit $(git rev-parse --short HEAD)"

record() {  # record OUT.txt python -m module flags...
  local out=$1
  shift
  echo "$HEAD: $*" >"$out"
  echo "+ $*"
  "$@" 2>&1 | tee -a "$out" | tail -n 3
}

for stage in $STAGES; do
  case $stage in
  templates)
    for m in trot canter jump pace stand sit; do
      record "$R/templates/$m.txt" python -m tmt_dmc.templates.evaluate --motion=$m --episodes=100 \
        --seed=0 --push_dv=0.5 --json_out=$R/templates/$m.json --video_out=$R/templates/$m.mp4
    done
    record "$R/templates/jump_leap.txt" python -m benchmarks.jump_leap --json_out=$R/templates/jump_leap.json
    record "$R/templates/summary.txt" python -m benchmarks.templates --from_results=$R/templates \
      --json_out=$R/templates/summary.json
    ;;
  tensor)
    record "$R/tensor/build.txt" python -m tmt_dmc.tensor.build --vocab=trot,canter,jump --noresume
    for s in quality outcome stability value random; do
      record "$R/tensor/evaluate_$s.txt" python -m tmt_dmc.tensor.evaluate --vocab=trot,canter,jump \
        --trials=200 --seed=0 --selection=$s --json_out=$R/tensor/evaluate_$s.json
    done
    record "$R/tensor/plots.txt" python -m benchmarks.plot_tensor \
      --pair=canter:jump,jump:canter,trot:jump --out=$R/tensor/plots
    all=trot,canter,jump,pace,stand,sit
    record "$R/tensor_all/build.txt" python -m tmt_dmc.tensor.build --vocab=$all --cells=12 \
      --repetitions=4 --noresume
    record "$R/tensor_all/evaluate_quality.txt" python -m tmt_dmc.tensor.evaluate --vocab=$all \
      --trials=200 --seed=0 --selection=quality --json_out=$R/tensor_all/evaluate_quality.json
    ;;
  tasks)
    for w in 0.1 0.2 0.4 0.645 0.9675; do
      record "$R/tasks/hole_jump_${w}m.txt" python -m tmt_dmc.tasks.evaluate --task=hole_jump \
        --episodes=100 --seed=0 --hole_width=$w --json_out=$R/tasks/hole_jump_${w}m.json
    done
    ;;
  compare)
    # The baselines trained on the old jump carry its hash; the T+C runs are reused.
    rm -rf "$R/compare/runs/gating/trot+canter+jump" "$R/compare/runs/imitation/trot+canter+jump"
    record "$R/compare/compare.txt" python -m benchmarks.compare --trials=200 --seed=0 \
      --budget_frames=1500000 --budget_hours=0.25
    ;;
  *)
    echo "unknown stage $stage; expected some of: templates tensor tasks compare" >&2
    exit 2
    ;;
  esac
done
