#!/usr/bin/env bash
# Reruns every shipped figure that depends on the templates, after a new checkpoint in
# tmt_dmc/templates/checkpoints/: the four shipped tensors (T+C, T+C+J, all six, and
# trot+canter+stand+sit for goal_reach; written with tensor.build --ship), the template,
# tensor, task and Table 1 figures (benchmarks.compare --out=benchmarks/results/compare),
# and the all-six tensor's reliable options (the options stage: routes and the speed ramp).
# About 2.5 hours on 2 cores (the tasks stage alone about 25 minutes, options about 40),
# and the curve stage's training about 22 core-hours more (resumable); Table 1 reads
# wall-clock training hours, so leave the machine otherwise idle while it runs.
#
#   bash benchmarks/rerun_figures.sh            # everything
#   bash benchmarks/rerun_figures.sh templates  # one stage: templates tensor options tasks
#                                               # curve compare
#   MOTIONS=canter bash benchmarks/rerun_figures.sh  # re-evaluate only the changed templates
#   MOTIONS=jump TENSORS="tcj all" GOAL=0 bash benchmarks/rerun_figures.sh  # a new jump only:
#       the T+C and goal tensors (tc, goal) and the goal_reach figure have no jump in them
#   bash benchmarks/rerun_figures.sh heldout    # the headline tables on the held-out seeds
#       (SEEDS, default "7001 8001", docs/benchmarks.md#held-out-seeds), after the others:
#       T+C+J (every selection, and alpha=sum), all six, the tasks, Table 1 (compare's
#       checkpoints reused), into *_seed<S>.json beside the seed-0 figures
#
# Each command's output goes to a .txt beside its JSON, headed by the command and commit.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1 MUJOCO_GL="${MUJOCO_GL:-osmesa}"
R=benchmarks/results
STAGES="${*:-templates tensor options tasks curve compare}"
HEAD="# $(date -u +%F) commit $(git rev-parse --short HEAD)"

wants() {  # wants TENSOR: is it among $TENSORS (default: all four)?
  [[ " ${TENSORS:-tc tcj all goal} " == *" $1 "* ]]
}

tasks_on() {  # tasks_on SEED SUFFIX: the task figures, episodes from SEED on, into *SUFFIX.json
  local seed=$1 suffix=$2
  for w in 0.1 0.2 0.4 0.645 0.9675; do
    record "$R/tasks/hole_jump_${w}m$suffix.txt" python -m tmt_dmc.tasks.evaluate --task=hole_jump \
      --episodes=100 --seed=$seed --hole_width=$w --json_out=$R/tasks/hole_jump_${w}m$suffix.json
  done
  for w in 0.4 0.645; do
    record "$R/tasks/hole_jump_2x${w}m$suffix.txt" python -m tmt_dmc.tasks.evaluate --task=hole_jump \
      --episodes=100 --seed=$seed --hole_width=$w --holes=2 --platform_length=6 \
      --json_out=$R/tasks/hole_jump_2x${w}m$suffix.json
    # The task's default 4 m platform between the holes.
    record "$R/tasks/hole_jump_2x${w}m_platform4$suffix.txt" python -m tmt_dmc.tasks.evaluate \
      --task=hole_jump --episodes=100 --seed=$seed --hole_width=$w --holes=2 \
      --json_out=$R/tasks/hole_jump_2x${w}m_platform4$suffix.json
  done
  if [[ "${GOAL:-1}" != 0 ]]; then
    record "$R/tasks/goal_reach$suffix.txt" python -m tmt_dmc.tasks.evaluate --task=goal_reach \
      --episodes=100 --seed=$seed --distance_min=3 --distance_max=10 \
      --json_out=$R/tasks/goal_reach$suffix.json
  fi
}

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
    mkdir -p "$R/templates/seed1"
    for m in ${MOTIONS:-trot canter jump pace stand sit walk pronk}; do
      record "$R/templates/$m.txt" python -m tmt_dmc.templates.evaluate --motion=$m --episodes=100 \
        --seed=0 --push_dv=0.5 --json_out=$R/templates/$m.json --video_out=$R/templates/$m.mp4
      # A second seed of the same protocol (pushes, starts, fidelity worlds), no video.
      record "$R/templates/seed1/$m.txt" python -m tmt_dmc.templates.evaluate --motion=$m \
        --episodes=100 --seed=1 --push_dv=0.5 --json_out=$R/templates/seed1/$m.json
    done
    if [[ " ${MOTIONS:-jump} " == *" jump "* ]]; then
      record "$R/templates/jump_leap.txt" python -m benchmarks.jump_leap \
        --json_out=$R/templates/jump_leap.json
    fi
    for dir_seed in templates:0 templates/seed1:1; do
      dir=${dir_seed%%:*}
      record "$R/$dir/summary.txt" python -m benchmarks.templates --from_results=$R/$dir \
        --seed=${dir_seed#*:} --json_out=$R/$dir/summary.json --fidelity_md=$R/$dir/fidelity.md
    done
    ;;
  tensor)
    pairs=""
    wants tc && pairs+=" tensor_tc:trot,canter"
    wants tcj && pairs+=" tensor:trot,canter,jump"
    for pair in $pairs; do
      dir=${pair%%:*} vocab=${pair#*:}
      record "$R/$dir/build.txt" python -m tmt_dmc.tensor.build --vocab=$vocab --ship --noresume
      for s in quality outcome stability value random; do
        record "$R/$dir/evaluate_$s.txt" python -m tmt_dmc.tensor.evaluate --vocab=$vocab \
          --trials=200 --seed=0 --selection=$s --json_out=$R/$dir/evaluate_$s.json
      done
    done
    if wants tcj; then
      # α as the paper's sum, beside the default mean (docs/tensor.md's departures).
      record "$R/tensor/evaluate_quality_sum.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=trot,canter,jump --trials=200 --seed=0 --selection=quality --alpha=sum \
        --json_out=$R/tensor/evaluate_quality_sum.json
      # Beyond the paper: the speed directive raised after a switch (UnifiedController).
      record "$R/tensor/evaluate_quality_ramp.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=trot,canter,jump --trials=200 --seed=0 --selection=quality --speed_ramp=1.0 \
        --json_out=$R/tensor/evaluate_quality_ramp.json
      record "$R/tensor/plots.txt" python -m benchmarks.plot_tensor \
        --pair=canter:jump,jump:canter,trot:jump --out=$R/tensor/plots
    fi
    if wants all; then
      all=trot,canter,jump,pace,stand,sit
      record "$R/tensor_all/build.txt" python -m tmt_dmc.tensor.build --vocab=$all --ship \
        --cells=12 --repetitions=4 --noresume
      record "$R/tensor_all/evaluate_quality.txt" python -m tmt_dmc.tensor.evaluate --vocab=$all \
        --trials=200 --seed=0 --selection=quality --json_out=$R/tensor_all/evaluate_quality.json
      record "$R/tensor_all/evaluate_quality_ramp.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$all --trials=200 --seed=0 --selection=quality --speed_ramp=1.0 \
        --json_out=$R/tensor_all/evaluate_quality_ramp.json
      record "$R/tensor_all/evaluate_quality_sum.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$all --trials=200 --seed=0 --selection=quality --alpha=sum \
        --json_out=$R/tensor_all/evaluate_quality_sum.json
    fi
    if wants goal; then
      goal=trot,canter,stand,sit
      record "$R/tensor_goal/build.txt" python -m tmt_dmc.tensor.build --vocab=$goal --ship \
        --cells=12 --repetitions=4 --noresume
      record "$R/tensor_goal/evaluate_quality.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$goal --trials=50 --seed=0 --selection=quality \
        --json_out=$R/tensor_goal/evaluate_quality.json
    fi
    ;;
  options)
    # The all-six tensor's documented reliable options (docs/tensor.md#choosing-the-
    # controllers-options): success rates measured on seed 1 rate the routes' edges, then
    # the direct picks, the ramp and routes with the ramp on seed 0 and the held-out seed 2.
    all=trot,canter,jump,pace,stand,sit
    rr=$R/tensor_all/route_reliability
    mkdir -p "$rr"
    record "$rr/evaluate_quality_seed1.txt" python -m tmt_dmc.tensor.evaluate --vocab=$all \
      --trials=200 --seed=1 --selection=quality --json_out=$rr/evaluate_quality_seed1.json
    for seed in 0 2; do
      if [[ $seed == 2 ]]; then
        record "$rr/evaluate_quality_seed2.txt" python -m tmt_dmc.tensor.evaluate --vocab=$all \
          --trials=200 --seed=2 --selection=quality --json_out=$rr/evaluate_quality_seed2.json
        record "$rr/evaluate_quality_ramp_seed2.txt" python -m tmt_dmc.tensor.evaluate \
          --vocab=$all --trials=200 --seed=2 --selection=quality --speed_ramp=1.0 \
          --json_out=$rr/evaluate_quality_ramp_seed2.json
      fi
      record "$rr/evaluate_quality_route_seed$seed.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$all --trials=200 --seed=$seed --selection=quality --route --route_max_s=3 \
        --route_reliability=$rr/evaluate_quality_seed1.json \
        --json_out=$rr/evaluate_quality_route_seed$seed.json
      record "$rr/evaluate_quality_route_ramp_seed$seed.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$all --trials=200 --seed=$seed --selection=quality --route --route_max_s=3 \
        --route_reliability=$rr/evaluate_quality_seed1.json --speed_ramp=1.0 \
        --json_out=$rr/evaluate_quality_route_ramp_seed$seed.json
    done
    ;;
  tasks)
    tasks_on 0 ""
    record "$R/tasks/jump_plans.txt" python -m benchmarks.jump_plans \
      --json_out=$R/tasks/jump_plans.json --plot_out=$R/tasks/jump_plans.png
    ;;
  curve)
    # Motion Imitation and the Gating Network on the templates' samples of each step, one
    # run each (hours: 1.9e8 samples a strategy, about 11 h a core), their snapshots on the
    # way evaluated; resumed where it stopped. After a retrained template, remove
    # runs/compare first: its runs are refused (their budget, the templates' samples, and
    # the gate's templates changed), and the curve's points are evaluated afresh.
    record "$R/compare/budget_curve.txt" python -m benchmarks.budget_curve \
      --runs_dir=runs/compare --out=$R/compare --trials=200 --seed=0
    ;;
  compare)
    # The curve stage's final checkpoints (trained there if missing).
    record "$R/compare/compare.txt" python -m benchmarks.compare --out=$R/compare --trials=200 \
      --seed=0 --budget_of_templates --budget_hours=48 --runs_dir=runs/compare
    ;;
  heldout)
    # Fixed before their results were seen; nothing is tuned on them.
    all=trot,canter,jump,pace,stand,sit
    for seed in ${SEEDS:-7001 8001}; do
      for s in quality outcome stability value random; do
        record "$R/tensor/evaluate_${s}_seed$seed.txt" python -m tmt_dmc.tensor.evaluate \
          --vocab=trot,canter,jump --trials=200 --seed=$seed --selection=$s \
          --json_out=$R/tensor/evaluate_${s}_seed$seed.json
      done
      for vocab in trot,canter,jump:tensor $all:tensor_all; do
        record "$R/${vocab#*:}/evaluate_quality_sum_seed$seed.txt" python -m tmt_dmc.tensor.evaluate \
          --vocab=${vocab%%:*} --trials=200 --seed=$seed --selection=quality --alpha=sum \
          --json_out=$R/${vocab#*:}/evaluate_quality_sum_seed$seed.json
      done
      record "$R/tensor_all/evaluate_quality_seed$seed.txt" python -m tmt_dmc.tensor.evaluate \
        --vocab=$all --trials=200 --seed=$seed --selection=quality \
        --json_out=$R/tensor_all/evaluate_quality_seed$seed.json
      tasks_on "$seed" "_seed$seed"
      record "$R/compare/compare_seed$seed.txt" python -m benchmarks.compare --out=$R/compare \
        --trials=200 --seed=0 --eval_seed=$seed --budget_of_templates --budget_hours=48 \
        --runs_dir=runs/compare
    done
    ;;
  *)
    echo "unknown stage $stage; expected some of: templates tensor options tasks curve compare heldout" >&2
    exit 2
    ;;
  esac
done
