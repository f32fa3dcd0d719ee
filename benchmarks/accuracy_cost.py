"""Accuracy against cost: every validation error of each solver configuration beside its CPU s per env*t*.

For each configuration (``NAME=FIELD:VALUE,FIELD:VALUE``; defaults: the uniform grids 10, 20, 30, 40
cells/D at the default lattice velocity and bulk viscosity) this runs ``afc-graph validate --jets 0.05``
(uncontrolled, symmetric and jet-response cases, jet flux) and one-thread throughput measurements on
the native kernel (one flow, and a batch of 16 as the RL envs run), and prints one JSON line with the
relative errors against the references, the jet-response errors against the converged jet reference
(``validation.JET_REFERENCE``), the drag's ringing and the cost. A list value is written in brackets:
``r40=cells_per_diameter:40,refinement_ends:[3.5,7.0]``. ``--plot FILE`` draws the frontier from the JSON
lines of ``--results`` files.

    python benchmarks/accuracy_cost.py --configs n10=cells_per_diameter:10 n20=cells_per_diameter:20 > results.jsonl
    python benchmarks/accuracy_cost.py --results benchmarks/results/accuracy_cost.jsonl --plot docs/figures/frontier.png
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import torch
from solver_throughput import measure

from afc_graph import validation
from afc_graph.cli import parse_override

DEFAULT_CONFIGS = [f"n{n}=cells_per_diameter:{n}" for n in (10, 20, 30, 40)]


def parse_config(text: str) -> tuple[str, dict]:
    """``NAME=FIELD:VALUE,...`` -> (name, SolverConfig overrides)."""
    name, sep, body = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=FIELD:VALUE,..., got {text!r}")
    items = re.split(r",(?![^\[]*\])", body)  # commas inside [...] belong to a list value
    return name, dict(parse_override(item.replace(":", "=", 1)) for item in items if item)


def run(name: str, overrides: dict, steps: int, repeats: int) -> dict:
    overrides = dict(overrides)
    n = overrides.pop("cells_per_diameter", None) or validation.SolverConfig().cells_per_diameter
    wall0 = time.perf_counter()
    result, _ = validation.validate(n, jets=0.05, compile=True, overrides=overrides)
    speed = measure(n, 1, "native", steps, repeats, overrides=overrides,
                    lattice_velocity=result["lattice_velocity"])
    batched = measure(n, 16, "native", max(steps // 8, 10), repeats, overrides=overrides,
                      lattice_velocity=result["lattice_velocity"])
    return {"bench": "accuracy_cost", "name": name, "cells_per_diameter": n, "set": overrides,
            "errors": validation.relative_errors(result), "cd_ringing_rms": result["cd_ringing_rms"],
            "cd_max": result["cd_max"],
            "cl_max": result["cl_max"], "cpu_s_per_env_tstar": speed["cpu_s_per_env_tstar"],
            "cpu_s_per_env_tstar_batch16": batched["cpu_s_per_env_tstar"],
            "nodes": speed["nodes"], "validate_wall_s": round(time.perf_counter() - wall0, 1), "result": result}


def table(rows: list[dict], sources: list[str]) -> dict:
    """The accuracy table the package ships: per configuration its non-default SolverConfig fields and errors."""
    defaults = validation.SolverConfig().to_dict()
    out = []
    for r in rows:
        config = validation.SolverConfig(**{**r["set"], "cells_per_diameter": r["cells_per_diameter"]}).to_dict()
        out.append({"name": r["name"], "config": {k: v for k, v in config.items() if v != defaults.get(k)},
                    "errors": validation.relative_errors(r["result"]), "cd_ringing_rms": r["cd_ringing_rms"],
                    "cd_max": r["cd_max"], "cpu_s_per_env_tstar": r["cpu_s_per_env_tstar"]})
    return {"source": "python benchmarks/accuracy_cost.py --results " + " ".join(sources), "configurations": out}


def pareto_front(cost: list[float], error: list[float]) -> list[int]:
    """Indices of the configurations no other one beats on both cost and error, cheapest first."""
    order = sorted(range(len(cost)), key=lambda i: (cost[i], error[i]))
    front, best = [], float("inf")
    for i in order:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return front


def plot(rows: list[dict], path: Path) -> Path:
    from afc_graph.plots import pyplot

    plt = pyplot()
    keys = [("mean_cd", "⟨C_D⟩"), ("strouhal", "St"), ("symmetric_cd", "symmetric C_D"), ("cl_max", "C_L,max"),
            ("jet_mean_cd", "jets ⟨C_D⟩"), ("jet_mean_cl", "jets ⟨C_L⟩"), ("jet_strouhal", "jets St")]
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for r in rows:  # from the raw values, against the references of this checkout
        r["errors"] = validation.relative_errors(r["result"])
    cost = [r["cpu_s_per_env_tstar"] for r in rows]
    for key, label in keys:
        ax.plot(cost, [100 * abs(r["errors"].get(key, float("nan"))) for r in rows], "o", alpha=0.8, label=label)
    worst = [100 * max(abs(v) for k, v in r["errors"].items() if k != "jet_flux_error") for r in rows]
    refined = [bool(r["set"].get("refinement_ends")) for r in rows]
    for flag, marker, label in ((False, "kx", "worst of all, uniform grid"),
                                (True, "ks", "worst of all, refined grid")):
        xs = [x for x, f in zip(cost, refined) if f == flag]
        ax.plot(xs, [y for y, f in zip(worst, refined) if f == flag], marker, ms=8, mew=2, mfc="none", label=label)
    front = pareto_front(cost, worst)
    ax.plot([cost[i] for i in front], [worst[i] for i in front], color="k", lw=0.8, alpha=0.6,
            label="frontier (worst error)")
    for k, i in enumerate(front):  # only the frontier is named: the other points crowd it
        ax.annotate(rows[i]["name"], (cost[i], worst[i]), textcoords="offset points",
                    xytext=(4, 6 if k % 2 else -11), fontsize=7)
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.axhline(2.0, color="grey", lw=0.8, ls=":")
    ax.axvline(0.15, color="grey", lw=0.8, ls="--")  # the cost bar
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU s per env·t* (native kernel, one core)")
    ax.set_ylabel("|relative error| (%)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--configs", nargs="+", type=parse_config, default=None, metavar="NAME=FIELD:VALUE,...")
    p.add_argument("--steps", type=int, default=200, help="solver steps per timed call (default 200)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--results", nargs="+", default=None, help="JSON-line files to plot instead of running")
    p.add_argument("--plot", default=None, help="write the frontier figure here")
    p.add_argument("--table", default=None, help="write the measured errors as the package's accuracy table "
                   "(afc_graph/accuracy.json) here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    if args.results:
        rows = [json.loads(line) for f in args.results for line in Path(f).read_text().splitlines()
                if line.strip() and json.loads(line).get("bench") == "accuracy_cost"]
    else:
        rows = []
        for name, overrides in args.configs or [parse_config(c) for c in DEFAULT_CONFIGS]:
            rows.append(run(name, overrides, args.steps, args.repeats))
            print(json.dumps(rows[-1]), flush=True)
    rows.sort(key=lambda r: r["cpu_s_per_env_tstar"])  # the table and the figure, cheapest first
    if args.plot:
        print(f"wrote {plot(rows, Path(args.plot))}", file=sys.stderr)
    if args.table:
        Path(args.table).write_text(json.dumps(table(rows, args.results or ["this run"]), indent=1) + "\n")
        print(f"wrote {args.table}", file=sys.stderr)


if __name__ == "__main__":
    main()
