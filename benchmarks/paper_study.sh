#!/usr/bin/env bash
# The paper's study at 10 cells/D on a 2-core CPU: train GCN and MLP (and a reflection-equivariant GCN),
# evaluate them greedily, and run the invariance experiments. Not part of CI (about 1.5 h on 2 cores).
# Figures and tables land in docs/experiments/ and are quoted in docs/training.md and docs/experiments.md.
set -euo pipefail
cd "$(dirname "$0")/.."
AFC=${AFC:-.venv/bin/afc-graph}
export OMP_NUM_THREADS=1
mkdir -p runs docs/experiments

# 1. training (GCN and MLP in parallel, one core each), then the equivariant GCN on the centred geometry
$AFC train --policy gcn --iterations 60 --envs 16 --seed 0 --compile --out runs/learn_gcn --quiet > runs/learn_gcn.log &
$AFC train --policy mlp --iterations 60 --envs 16 --seed 0 --compile --out runs/learn_mlp --quiet > runs/learn_mlp.log &
wait
$AFC train --scenario cylinder11_centred --policy egcn --iterations 20 --envs 16 --seed 0 --compile \
    --out runs/learn_egcn --quiet > runs/learn_egcn.log &

# 2. greedy evaluation over t* in [0, 100] against the uncontrolled and symmetric baselines
for p in gcn mlp; do
  $AFC evaluate --checkpoint runs/learn_$p/checkpoint.pt --t-end 100 --out docs/experiments/eval_$p
done

# 3. shuffled probes and layout transfer
$AFC invariance --checkpoint runs/learn_gcn/checkpoint.pt runs/learn_mlp/checkpoint.pt --transform permute \
    --seeds 3 --t-end 20 --out docs/experiments/permute
for target in wake9 ring random11; do
  $AFC invariance --checkpoint runs/learn_gcn/checkpoint.pt --transform layout=$target --seeds 2 --t-end 20 \
      --out docs/experiments/layout_$target
done
wait

# 4. reflection (needs the equivariant GCN)
$AFC invariance --checkpoint runs/learn_gcn/checkpoint.pt runs/learn_egcn/checkpoint.pt runs/learn_mlp/checkpoint.pt \
    --transform reflect --seeds 2 --t-end 20 --out docs/experiments/reflect
