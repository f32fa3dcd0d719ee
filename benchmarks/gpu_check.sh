#!/usr/bin/env bash
# The GPU checks in one prepared run, for a session that is lent a GPU:
#
#     bash benchmarks/gpu_check.sh          # on the device machine; writes $OUT (default results/gpu)
#
# 1. CUDA agrees with the CPU: eager and inductor steps on CUDA against the eager and native
#    CPU steps, float64, 40 steps with jets on, on a uniform grid (8 cells/D), on a refined one
#    (16 -> 8 cells/D; the blocks and interfaces in torch on CUDA, all in the kernel on the CPU) and
#    on one with a 16 cells/D box inside 8 cells/D; one JSON line of max differences per grid.
# 2. Throughput at 40 cells/D, U = 0.03 (the default), B = 1, 64, 256, eager and inductor, uniform, on
#    the strip grid (refinement_ends [5, 10]) and on the scenarios' grid (ends [5, 8], the 40 cells/D
#    box [1, 1.1], the incompressible equilibrium, bulk viscosity 20) (benchmarks/solver_throughput.py JSON lines).
#
# Needs only torch, numpy and scipy (the image's); AFC_GRAPH_CACHE is set so platformdirs is not
# needed. A smoke run on the CPU: DEVICE=cpu BATCHES=1 RESOLUTION=10 bash benchmarks/gpu_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
export AFC_GRAPH_CACHE="${AFC_GRAPH_CACHE:-${TMPDIR:-/tmp}/afc-graph-cache}"
OUT="${OUT:-results/gpu}"
DEVICE="${DEVICE:-cuda}"
BATCHES="${BATCHES:-1 64 256}"
RESOLUTION="${RESOLUTION:-40}"
mkdir -p "$OUT"
if command -v nvidia-smi >/dev/null; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
fi
python3 - "$DEVICE" <<'EOF' | tee "$OUT/agreement.jsonl"
import json, sys
import torch
from afc_graph.solver import CylinderFlow, FlowState, SolverConfig

device = sys.argv[1]
short = dict(cells_per_diameter=16, refinement_ends=[4.0], length=10.0, sponge_length=1.0)
for cfg in (SolverConfig(cells_per_diameter=8), SolverConfig(**short),
            SolverConfig(**short, height=4.0, refinement_box=[1.0, 1.25])):
  ref = CylinderFlow(cfg, dtype=torch.float64)
  state = ref.initial_state(3)
  noise = 1 + 1e-3 * torch.randn(state.populations.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
  state = FlowState(state.populations * noise, state.jet_strength, state.step)
  command = torch.tensor([0.05, -0.03, 0.0], dtype=torch.float64)
  expected, expected_rec = ref.advance(state, command, 40)
  row = {"bench": "cuda_agreement", "device": device, "torch": torch.__version__, "refined": bool(cfg.refinement_ends),
         "box": bool(cfg.box)}
  runs = [("native_cpu", CylinderFlow(cfg, dtype=torch.float64, compile="native"), "cpu")]
  runs += [(f"{mode}_{device}", CylinderFlow(cfg, device=device, dtype=torch.float64, compile=compile), device)
           for mode, compile in (("eager", False), ("inductor", "inductor"))]
  for name, flow, dev in runs:
      moved = FlowState(state.populations.to(dev), state.jet_strength.to(dev), state.step.to(dev))
      got, rec = flow.advance(moved, command.to(dev), 40)
      row[name] = {"backend": flow.backend,
                   "populations": float((got.populations.cpu() - expected.populations).abs().max()),
                   "drag": float((rec.drag.cpu() - expected_rec.drag).abs().max()),
                   "lift": float((rec.lift.cpu() - expected_rec.lift).abs().max())}
  print(json.dumps(row))
EOF
# shellcheck disable=SC2086
python3 benchmarks/solver_throughput.py --device "$DEVICE" --resolution "$RESOLUTION" --lattice-velocity 0.03 \
    --batch $BATCHES --modes eager inductor --steps 300 --repeats 5 | tee "$OUT/throughput_$DEVICE.jsonl"
if (( RESOLUTION >= 16 && RESOLUTION % 4 == 0 )); then  # two levels need 4 cells/D on the coarsest block
    # shellcheck disable=SC2086
    python3 benchmarks/solver_throughput.py --device "$DEVICE" --resolution "$RESOLUTION" --lattice-velocity 0.03 \
        --batch $BATCHES --modes eager inductor --steps 100 --repeats 3 --set "refinement_ends=[5.0,10.0]" \
        | tee "$OUT/throughput_refined_$DEVICE.jsonl"
fi
if (( RESOLUTION % 40 == 0 )); then  # the box's edges lie on faces of the 20 cells/D block
    # shellcheck disable=SC2086
    python3 benchmarks/solver_throughput.py --device "$DEVICE" --resolution "$RESOLUTION" --lattice-velocity 0.03 \
        --batch $BATCHES --modes eager inductor --steps 100 --repeats 3 --set "refinement_ends=[5.0,8.0]" \
        "refinement_box=[1.0,1.1]" equilibrium=incompressible bulk_viscosity_ratio=20 \
        | tee "$OUT/throughput_box_$DEVICE.jsonl"
fi
