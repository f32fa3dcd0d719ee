"""Training runs side by side: their learning curves, and one JSON line per setting at matched iterations.

Each run is ``LABEL=DIR`` (a directory with progress.csv); runs given the same label are seeds of one
setting. The JSON line of a setting holds, over the first ``n`` iterations (the fewest any run has): the
mean return, the mean C_D of the episodes and the critic's explained variance over the last 5 of them, and
the median number of actor epochs and approximate KL over all ``n``; with several seeds each figure is
their mean with its range. Where every seed's run holds a greedy evaluation (``DIR/eval/evaluation.json``),
the line adds its figures over each evaluated window (drag reduction, r_D, C_L amplitude, mean and
amplitude of Q/Q_ref). The figure draws each setting's mean over its seeds, shaded over their range.

    python benchmarks/compare_runs.py "GCN, tanh critic=docs/experiments/study/tanh_critic/gcn_s0" \\
        "GCN, linear critic=docs/experiments/study/gcn_s0" --out docs/experiments/study/critic/accurate_grid.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from study_summary import read_progress

from afc_graph.statistics import spread
from agents.figures import training_curves

#: (progress key, name, how it is reduced over the iterations)
CURVES = (("charts/episodic_return", "return_last5", "last5"), ("charts/mean_drag", "mean_drag_last5", "last5"),
          ("losses/explained_variance", "explained_variance_last5", "last5"),
          ("losses/actor_epochs", "actor_epochs_median", "median"), ("losses/approx_kl", "approx_kl_median", "median"))
#: (name, how it is read from one window of evaluation.json)
EVALUATED = (("drag_reduction_percent", lambda w: w["drag_reduction_percent"]), ("r_D", lambda w: w["r_D"]),
             ("amp_cl", lambda w: w["controlled"]["amp_cl"]), ("mean_q", lambda w: w["controlled"]["mean_q"]),
             ("amp_q", lambda w: w["controlled"]["amp_q"]))


def _over_seeds(values: list[float]):
    """One seed's value, or the seeds' mean with their range."""
    return values[0] if len(values) == 1 else spread(values)


def _reduce(history: list[dict], key: str, how: str, n: int) -> float:
    values = [h.get(key, np.nan) for h in (history[max(0, n - 5):n] if how == "last5" else history[:n])]
    return float(np.mean(values) if how == "last5" else np.median(values))


def setting_row(label: str, runs: list[tuple[Path, list[dict]]], n: int) -> dict:
    """The JSON line of one setting: its seeds' figures at iteration ``n`` and their evaluations."""
    row = {"bench": "compare_runs", "run": label, "seeds": len(runs), "iterations": n,
           "of": [len(history) for _, history in runs]}
    for key, name, how in CURVES:
        row[name] = _over_seeds([_reduce(history, key, how, n) for _, history in runs])
    reports = [path / "eval" / "evaluation.json" for path, _ in runs]
    if all(r.exists() for r in reports):
        windows = [json.loads(r.read_text())["windows"] for r in reports]
        for window in windows[0]:
            if all(window in w for w in windows):
                row[window] = {name: _over_seeds([float(read(w[window])) for w in windows]) for name, read in EVALUATED}
    return row


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    p.add_argument("--out", type=Path, default=None, help="write the learning curves here")
    args = p.parse_args(argv)
    settings: dict[str, list[tuple[Path, list[dict]]]] = {}
    for item in args.runs:
        label, sep, path = item.rpartition("=")
        if not sep or not label:
            p.error(f"expected LABEL=DIR, got {item!r}")
        settings.setdefault(label, []).append((Path(path), read_progress(Path(path) / "progress.csv")))
    n = min(len(history) for runs in settings.values() for _, history in runs)
    out = []
    for label, runs in settings.items():
        row = setting_row(label, runs, n)
        print(json.dumps(row))
        out.append(row)
    if args.out:
        training_curves([(label, [history for _, history in runs]) for label, runs in settings.items()], args.out)
    return out


if __name__ == "__main__":
    main()
