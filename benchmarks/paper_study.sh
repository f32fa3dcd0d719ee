#!/usr/bin/env bash
# The paper's study on the scenarios' accurate grid: GCN (3 seeds), MLP (2 seeds) and the reflection-
# equivariant GCN (on the centred geometry) trained with the paper's PPO settings, 32 episodes per
# iteration; greedy evaluation of each; the invariance experiments on those policies; the summary
# (learning curves with the seed spread, plateau check, tables) by benchmarks/study_summary.py.
#
#   bash benchmarks/paper_study.sh            # the study, into docs/experiments/study/
#   bash benchmarks/paper_study.sh --smoke    # every step on the fast grid with tiny budgets (CI runs it)
#
# Every training run resumes from the checkpoint in its directory (--resume), so the study spans working
# sessions: rerun the script to continue. ITERATIONS (default 300) is each run's budget, JOBS the runs
# trained at once (default 1; each gets an equal share of the cores as its kernel threads: two runs of one
# thread each do more iterations per hour on 2 cores than one run of two threads), WORKERS the Ray rollout
# workers per run (docs/scaling.md; default 0: the native kernel on this machine's cores), RAY_ADDRESS a
# running Ray cluster to put them on, STUDY the output directory. Commit the run directories (checkpoints
# are small) when you stop.
set -euo pipefail
cd "$(dirname "$0")/.."
AFC=${AFC:-.venv/bin/afc-graph}
PYTHON=${PYTHON:-.venv/bin/python}

if [[ "${1:-}" == "--smoke" ]]; then
  STUDY=${STUDY:-$(mktemp -d)}
  TRAIN=(--fast-grid --envs 2 --t-end 1 --iterations 1)
  EVAL=(--t-end 2 --no-animation)
  INVARIANCE=(--t-end 1 --seeds 1)
  CHATTER=(--t-end 20)
  CHATTER_RATIOS=(10)
  KL_TRAIN=(--envs 2 --t-end 1 --iterations 1)
  KL_EVAL=(--t-end 2 --no-animation)
else
  STUDY=${STUDY:-docs/experiments/study}
  TRAIN=(--envs 32 --iterations "${ITERATIONS:-300}" --workers "${WORKERS:-0}")
  if [[ -n "${RAY_ADDRESS:-}" ]]; then TRAIN+=(--ray-address "$RAY_ADDRESS"); fi
  EVAL=(--t-end 100)
  INVARIANCE=(--t-end 20 --seeds 2)
  CHATTER=(--t-end 100)
  CHATTER_RATIOS=(10 20 40)
  KL_TRAIN=(--envs 16 --iterations 30)
  KL_EVAL=(--t-end 40 --no-animation)
fi
mkdir -p "$STUDY"
echo "study in $STUDY" >&2

run() {  # run POLICY SEED [SCENARIO]: train (resuming), then evaluate greedily
  local policy=$1 seed=$2 scenario=${3:-cylinder11} out="$STUDY/$1_s$2"
  $AFC train --scenario "$scenario" --policy "$policy" --seed "$seed" "${TRAIN[@]}" --out "$out" --resume --quiet \
      >> "$out.log"  # appended: a resumed run keeps its earlier log
  $AFC evaluate --checkpoint "$out/checkpoint.pt" "${EVAL[@]}" --out "$out/eval" --quiet > /dev/null
}

# 1. training and greedy evaluation (t* in [10, 20] and [50, 100] against the uncontrolled and symmetric flows),
#    JOBS runs at a time (the invariance experiments and the experiments of step 3 too)
JOBS=${JOBS:-1}
THREADS=$(( $(nproc) / JOBS > 0 ? $(nproc) / JOBS : 1 ))
launch() {  # launch STEP ARGS...: the step (run or experiment) in the background while fewer than JOBS run
  if (( JOBS > 1 )); then
    OMP_NUM_THREADS=$THREADS "$@" &
    if (( $(jobs -rp | wc -l) >= JOBS )); then wait -n; fi  # a failed run stops the script (set -e)
  else
    "$@"
  fi
}
wait_all() { for pid in $(jobs -p); do wait "$pid"; done; }
for seed in 0 1 2; do launch run gcn "$seed"; done
for seed in 0 1; do launch run mlp "$seed"; done
launch run egcn 0 cylinder11_centred
wait_all

# 2. invariance on these policies: shuffled probes, reflection, rotation, zero-shot layout transfer
ckpt() { echo "$STUDY/$1/checkpoint.pt"; }
launch $AFC invariance --checkpoint "$(ckpt gcn_s0)" "$(ckpt gcn_s1)" "$(ckpt gcn_s2)" "$(ckpt mlp_s0)" \
    "$(ckpt mlp_s1)" --transform permute "${INVARIANCE[@]}" --out "$STUDY/permute" --quiet > /dev/null
launch $AFC invariance --checkpoint "$(ckpt gcn_s0)" "$(ckpt egcn_s0)" "$(ckpt mlp_s0)" --transform reflect \
    "${INVARIANCE[@]}" --out "$STUDY/reflect" --quiet > /dev/null
launch $AFC invariance --checkpoint "$(ckpt gcn_s0)" "$(ckpt gcn_s1)" "$(ckpt gcn_s2)" --transform rotate --angle 30 \
    "${INVARIANCE[@]}" --out "$STUDY/rotate" --quiet > /dev/null
for target in wake9 ring random11; do
  launch $AFC invariance --checkpoint "$(ckpt gcn_s0)" "$(ckpt gcn_s1)" "$(ckpt gcn_s2)" --transform "layout=$target" \
      "${INVARIANCE[@]}" --out "$STUDY/layout_$target" --quiet > /dev/null
done
# 2b. why a policy chatters (benchmarks/chatter.py): the probes' response to one action (the jets ring the
#     channel's antisymmetric acoustic mode), on each run's geometry, and the GCNs' closed loops (the equivariant
#     one's too) at the bulk viscosity they trained on (10 nu) and with the sound damped more
mkdir -p "$STUDY/chatter"
for ratio in "${CHATTER_RATIOS[@]}"; do
  rm -f "$STUDY/chatter/zeta$ratio.jsonl"
  launch $PYTHON benchmarks/chatter.py "$(ckpt gcn_s0)" "$(ckpt gcn_s1)" "$(ckpt gcn_s2)" "$(ckpt egcn_s0)" \
      --set "bulk_viscosity_ratio=$ratio" "${CHATTER[@]}" --out "$STUDY/chatter/zeta$ratio.jsonl" > /dev/null
done
wait_all

# 3. why the policies learn slowly, on the fast grid (25 times cheaper; the learning dynamics are what is
#    compared), GCN seed 0: (a) the actor's epochs stop at the KL target: the paper's target against a looser
#    one, with the published tanh critic as first run; (b) that critic saturates once the returns leave its
#    range and then predicts a constant: the same two runs with the linear critic; (c) why the policies learn a
#    steady bias: the reward's lift average (0.25 t*) lets a steady lift through, so average it over one
#    shedding period instead; (d) why the GCN learns more slowly than the MLP: at the paper's learning rate a
#    few of its minibatch steps overshoot the KL target, so the GCN at that rate and at a quarter of it, and
#    the MLP at that rate, 3 seeds each
experiment() {  # experiment DIR POLICY SEED CRITIC_HEAD KL [TRAIN FLAGS...]
  local out=$1 policy=$2 seed=$3 head=$4 kl=$5
  shift 5
  mkdir -p "$(dirname "$out")"
  $AFC train --fast-grid --policy "$policy" --seed "$seed" --critic-head "$head" --target-kl "$kl" "${KL_TRAIN[@]}" "$@" \
      --out "$out" --resume --quiet >> "$out.log"
  $AFC evaluate --checkpoint "$out/checkpoint.pt" "${KL_EVAL[@]}" --out "$out/eval" --quiet > /dev/null
}
for kl in 0.025 0.1; do
  launch experiment "$STUDY/kl_target/kl$kl" gcn 0 tanh "$kl"
  launch experiment "$STUDY/critic/linear_kl$kl" gcn 0 linear "$kl"
done
launch experiment "$STUDY/reward/lift_period" gcn 0 linear 0.025 --set reward.lift_ema_time=3.3
for seed in 0 1 2; do
  launch experiment "$STUDY/actor_lr/gcn_lr2e-4_s$seed" gcn "$seed" linear 0.025
  launch experiment "$STUDY/actor_lr/gcn_lr5e-5_s$seed" gcn "$seed" linear 0.025 --actor-lr 5e-5 \
      --actor-lr-final 2.5e-5
  launch experiment "$STUDY/actor_lr/mlp_lr2e-4_s$seed" mlp "$seed" linear 0.025
done
wait_all

# 4. the summary: summary.md, summary.json, learning_curves.png
$PYTHON benchmarks/study_summary.py "$STUDY"
