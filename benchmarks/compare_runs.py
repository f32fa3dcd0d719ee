"""Training runs side by side: their learning curves, and one JSON line per run at matched iterations.

Each run is ``LABEL=DIR`` (a directory with progress.csv). The JSON line holds, over the first ``n``
iterations (the fewest any run has): the mean return, the mean C_D of the episodes and the critic's
explained variance over the last 5 of them.

    python benchmarks/compare_runs.py "GCN, tanh critic=docs/experiments/study/tanh_critic/gcn_s0" \\
        "GCN, linear critic=docs/experiments/study/gcn_s0" --out docs/experiments/study/critic/accurate_grid.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from study_summary import read_progress

from agents.figures import training_curves


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    p.add_argument("--out", type=Path, default=None, help="write the learning curves here")
    args = p.parse_args(argv)
    runs = []
    for item in args.runs:
        label, sep, path = item.rpartition("=")
        if not sep or not label:
            p.error(f"expected LABEL=DIR, got {item!r}")
        runs.append((label, read_progress(Path(path) / "progress.csv")))
    n = min(len(history) for _, history in runs)
    out = []
    for label, history in runs:
        last = history[max(0, n - 5):n]
        row = {"bench": "compare_runs", "run": label, "iterations": n, "of": len(history)}
        for key, name in (("charts/episodic_return", "return"), ("charts/mean_drag", "mean_drag"),
                          ("losses/explained_variance", "explained_variance")):
            row[f"{name}_last5"] = float(np.mean([h[key] for h in last]))
        print(json.dumps(row))
        out.append(row)
    if args.out:
        training_curves([(label, [history]) for label, history in runs], args.out)
    return out


if __name__ == "__main__":
    main()
