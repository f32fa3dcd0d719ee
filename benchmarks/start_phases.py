"""Greedy evaluation of checkpoints from every start phase of the bank.

`afc-graph evaluate` runs one closed loop, from one bank phase (``--phase``, default 0). Training episodes
start from phases drawn from the scenario's ``episode.start_phases``, so a policy can gain where the one
evaluation does not look. This runs the same greedy closed loop beside the uncontrolled flow
(``agents.evaluate.rollout``) from each phase and writes one JSON line per checkpoint: per phase, the mean
C_D of both flows over the whole run and the statistics of each window of ``afc-graph evaluate`` that the run
covers (drag reduction, r_D, r_F, C_L amplitude, ⟨Q⟩), and over the phases the mean and [lowest, highest] of
the drag reduction and of the controlled mean C_D.

    python benchmarks/start_phases.py docs/experiments/study/egcn_s0/checkpoint.pt --t-end 20
    python benchmarks/start_phases.py a.pt b.pt --t-end 20 --phases 0 4 --out phases.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import afc_graph
from afc_graph.statistics import spread
from agents.evaluate import drag_floor, rollout, statistics_table, strict_json
from agents.ppo import load_checkpoint, policy_from_checkpoint

#: The longest closed loop this runs, in t* (the bound keeps a typo from running for hours).
MAX_T_END = 1000.0


def start_phases(checkpoint, t_end: float, phases=None, device="cpu", cache_dir=None, compile=True) -> dict:
    """The greedy closed loop of ``checkpoint`` from each bank phase in ``phases`` (default: every phase)."""
    ckpt = load_checkpoint(checkpoint)
    policy, scenario, _ = policy_from_checkpoint(ckpt, device=device)
    env = afc_graph.make_env(scenario, num_envs=2, device=device, cache_dir=cache_dir, compile=compile)
    available = env.bank.n_phases
    phases = list(range(available)) if phases is None else list(phases)
    bad = [p for p in phases if not 0 <= p < available]
    if bad:
        raise ValueError(f"phases: {bad} outside the bank's phases 0..{available - 1}")
    floor = drag_floor(env, scenario)
    rows = []
    for phase in phases:
        res = rollout(env, policy, t_end, phase)
        windows = statistics_table(res, floor)
        rows.append({"phase": phase, "mean_cd_controlled": float(res["cd"][0].mean()),
                     "mean_cd_uncontrolled": float(res["cd"][1].mean()),
                     "windows": {w: {"drag_reduction_percent": r["drag_reduction_percent"], "r_D": r["r_D"],
                                     "r_F": r["r_F"], "amp_cl": r["controlled"]["amp_cl"],
                                     "mean_q": r["controlled"]["mean_q"]} for w, r in windows.items()}})
    over = {"mean_cd_controlled": spread([r["mean_cd_controlled"] for r in rows])}
    for w in rows[0]["windows"]:
        over[w] = {"drag_reduction_percent": spread([r["windows"][w]["drag_reduction_percent"] for r in rows])}
    return {"checkpoint": str(checkpoint), "iterations": int(ckpt["iteration"]), "scenario": scenario.name,
            "t_end": t_end, "phases": rows, "over_phases": over}


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoints", nargs="+", type=Path)
    p.add_argument("--t-end", type=float, default=20.0, help="simulated t* of each closed loop (default 20)")
    p.add_argument("--phases", type=int, nargs="+", help="bank phases to start from (default: every phase)")
    p.add_argument("--out", type=Path, help="append the JSON lines to this file too")
    p.add_argument("--device", default="cpu")
    p.add_argument("--cache-dir", type=Path)
    args = p.parse_args(argv)
    if not (math.isfinite(args.t_end) and 0 < args.t_end <= MAX_T_END):
        p.error(f"--t-end: {args.t_end} is not in (0, {MAX_T_END:g}]")
    missing = [str(c) for c in args.checkpoints if not c.is_file()]
    if missing:
        p.error(f"checkpoints: no such file: {', '.join(missing)}")
    found = []
    for checkpoint in args.checkpoints:
        try:
            row = start_phases(checkpoint, args.t_end, args.phases, args.device, args.cache_dir)
        except ValueError as err:
            p.error(str(err))
        line = json.dumps(strict_json(row), allow_nan=False)
        print(line, flush=True)
        if args.out:
            with open(args.out, "a") as fh:
                fh.write(line + "\n")
        found.append(row)
    return found


if __name__ == "__main__":
    main()
