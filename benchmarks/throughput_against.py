"""Solver throughput of the working tree against a baseline revision, measured in the same run.

The baseline's ``afc_graph`` and ``benchmarks`` are extracted from git (``git archive``) into a temporary
directory; then ``solver_throughput.py`` runs alternately from the baseline and from the working tree,
``--rounds`` times each, every run in its own process with its own kernel cache (so each side builds and
loads its own native kernel). Alternating the two sides spreads the load of a shared machine over both.
Every measurement is printed as a JSON line tagged with its side; the last line holds, per measured
configuration, the median CPU and wall seconds per env*t* of each side and their ratio.

    python benchmarks/throughput_against.py --baseline 28540ed --rounds 5 -- \
        --resolution 40 --batch 1 16 --modes native --threads 1 --lattice-velocity 0.03 --set refinement_ends=[5.0,10.0]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def extract(revision: str, into: Path) -> None:
    """``afc_graph`` and ``benchmarks`` of ``revision`` into ``into``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", revision, "afc_graph", "benchmarks"],
                             capture_output=True, check=True, timeout=120).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")


def measure(root: Path, cache: Path, args: list[str]) -> list[dict]:
    """The solver's JSON lines (the bandwidth line left out) of one ``solver_throughput.py`` run from ``root``."""
    env = {**os.environ, "PYTHONPATH": str(root), "AFC_GRAPH_CACHE": str(cache)}
    run = subprocess.run([sys.executable, str(root / "benchmarks" / "solver_throughput.py"), *args], env=env,
                         capture_output=True, text=True, check=True, timeout=3600)
    rows = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
    return [r for r in rows if r.get("bench") == "solver_throughput"]


def summary(rows: list[dict]) -> dict:
    """Median CPU and wall s per env*t* per (configuration, side), in the order measured, and the ratio
    of the working tree's CPU s to the baseline's."""
    keys = dict.fromkeys((r["resolution"], r["B"], json.dumps(r.get("set", {}), sort_keys=True)) for r in rows)
    out = []
    for n, b, overrides in keys:
        entry = {"resolution": n, "B": b, "set": json.loads(overrides)}
        for side in ("baseline", "working_tree"):
            sel = [r for r in rows if r["side"] == side and (r["resolution"], r["B"]) == (n, b)
                   and json.dumps(r.get("set", {}), sort_keys=True) == overrides]
            entry[side] = {"runs": len(sel),
                           "cpu_s_per_env_tstar": statistics.median(r["cpu_s_per_env_tstar"] for r in sel),
                           "wall_s_per_env_tstar": statistics.median(r["wall_s_per_env_tstar"] for r in sel)}
        entry["cpu_ratio"] = round(entry["working_tree"]["cpu_s_per_env_tstar"]
                                   / entry["baseline"]["cpu_s_per_env_tstar"], 4)
        out.append(entry)
    return {"bench": "throughput_against", "configurations": out}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baseline", required=True, help="git revision to compare against (e.g. a commit or HEAD~1)")
    p.add_argument("--rounds", type=int, default=3, help="runs of each side, alternating (default 3)")
    p.add_argument("throughput_args", nargs=argparse.REMAINDER, help="arguments of solver_throughput.py, after --")
    a = p.parse_args(argv)
    if a.rounds < 1:
        p.error(f"--rounds must be at least 1, got {a.rounds}")
    args = a.throughput_args[1:] if a.throughput_args[:1] == ["--"] else a.throughput_args
    with tempfile.TemporaryDirectory(prefix="afc-baseline-") as tmp:
        base = Path(tmp) / "tree"
        extract(a.baseline, base)
        sides = {"baseline": (base, Path(tmp) / "cache-baseline"), "working_tree": (ROOT, Path(tmp) / "cache-working")}
        rows = []
        for k in range(a.rounds):
            for side, (root, cache) in sides.items():
                for r in measure(root, cache, args):
                    r.update(side=side, round=k, revision=a.baseline if side == "baseline" else "working tree")
                    print(json.dumps(r), flush=True)
                    rows.append(r)
    print(json.dumps(summary(rows)))


if __name__ == "__main__":
    main()
