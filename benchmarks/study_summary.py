"""Summary of a training study: learning curves with the seed spread, plateau check, evaluation tables.

A study directory holds one run per policy and seed, ``<policy>_s<seed>/`` (``progress.csv``, and
``eval/evaluation.json`` with ``eval/series.npz`` once evaluated). This writes into the study directory
``summary.json``, ``summary.md`` (with the chatter measurements of ``chatter/*.jsonl``, written by
``benchmarks/chatter.py``, where there are any), ``learning_curves.png`` (return and mean C_D per iteration: the
mean over seeds, shaded from the lowest to the highest seed) and ``actuation_spectra.png`` (the spectra
of Q and C_L of every evaluated run over t* in [50, 100]), and prints the JSON.

Seeds of one policy may have reached different iterations (a study spans sessions): the policy's return
is compared at the iteration all its seeds have reached, and each evaluation names the iteration of the
checkpoint it was made from (marked stale in the run table when training went on after it).

Plateau criterion: a run has plateaued when its return, smoothed over a window of 10% of its iterations,
changed by less than 2% of the run's total gain over the last 20% of the iterations, up or down (a run
that loses ground is falling, not flat), its mean over the last 10 iterations lies within 2% of that total
gain of the smoothed return (so that a sudden fall, a collapse, is not taken for a plateau either before
the smoothing catches up with it), and the run has at least 50 iterations; ``iterations_to_plateau`` projects
how far a run still is from it, and ``plateau_meetings`` lists every stretch of iterations after which it
was met (a run may meet it and climb again). The actuation's spectrum is the Welch estimate of Q(t) over
t* in [50, 100]; its peak is quoted as a Strouhal number f D / U_b beside the uncontrolled lift's.

    python benchmarks/study_summary.py docs/experiments/study
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

import numpy as np
from scipy.signal import welch

from afc_graph.statistics import SHEDDING_BAND, power_share_above, spread
from agents.ppo import LEGACY_CRITIC_HEAD

#: Published results on the same benchmark, as their papers state them (drag reduction, r_D).
PUBLISHED = [
    ("seed paper, GCN and MLP alike (FLEXI, Ma 0.2, 11 probes)",
     "5.0% over t* 10–20, 4.3% over 50–100", "+27.3% / +9.1%"),
    ("Rabault et al. 2019, MLP, 11 probes (FEniCS)", "6.6% (C_D 3.20 → 2.99)", "−22%"),
    ("Rabault et al. 2019, MLP, 151 probes (FEniCS)", "about 8%", "–"),
]
RUN_NAME = re.compile(r"^(?P<policy>[a-z]+)_s(?P<seed>\d+)$")
MIN_ITERATIONS = 50


def plateau(returns, share: float = 0.02, span: int = 10) -> dict:
    """The plateau check of the module docstring on one run's returns per iteration. ``recent_offset_share``
    is the mean over the last ``span`` iterations less the smoothed return, as a share of the total gain:
    a fall of a few iterations barely moves a smoothed return over hundreds, so a collapse shows only here."""
    r = np.asarray(returns, dtype=float)
    n = len(r)
    if n < 2:
        return {"iterations": n, "plateaued": False, "late_gain_share": None, "recent_offset_share": None}
    w = max(1, n // 10)
    smooth = np.convolve(r, np.ones(w) / w, mode="valid")  # smooth[i]: mean of r[i : i + w]
    total = smooth[-1] - smooth[0]
    start = max(0, len(smooth) - 1 - int(round(0.2 * n)))
    late = smooth[-1] - smooth[start]
    ratio = None if total == 0 else float(late / abs(total))
    offset = None if total == 0 else float((r[-span:].mean() - smooth[-1]) / abs(total))
    met = n >= MIN_ITERATIONS and ratio is not None and abs(ratio) < share and abs(offset) <= share
    return {"iterations": n, "late_gain_share": ratio, "recent_offset_share": offset, "plateaued": bool(met)}


def iterations_to_plateau(returns, share: float = 0.02, span: int = 10, limit: int | None = None) -> int | None:
    """How many more iterations a run needs to meet the plateau criterion if its return stayed at its mean
    over the last ``span`` iterations (0 when it meets it now). A projection, not a forecast: a return that
    keeps rising pushes it back. None when not met within ``limit`` more iterations (default: four times
    the run's length, at least 200)."""
    r = [float(x) for x in returns]
    if not r:
        return None
    flat = float(np.mean(r[-span:]))
    limit = 4 * max(len(r), MIN_ITERATIONS) if limit is None else limit
    return next((k for k in range(limit + 1) if plateau(r + [flat] * k, share)["plateaued"]), None)


def plateau_meetings(returns, share: float = 0.02) -> list[tuple[int, int]]:
    """The stretches ``(first, last)`` of iterations after which the run met the plateau criterion, every
    prefix of its returns checked: a run that meets it once may climb again, so where it stopped says less
    than when it first met it."""
    r = [float(x) for x in returns]
    out = []
    for n in range(MIN_ITERATIONS, len(r) + 1):
        if plateau(r[:n], share)["plateaued"]:
            if out and out[-1][1] == n - 1:
                out[-1] = (out[-1][0], n)
            else:
                out.append((n, n))
    return out


def _stretches(pairs) -> str:
    return ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in pairs) or "–"


def block_means(history: list[dict], size: int = 20) -> list[dict]:
    """The mean return over each block of ``size`` iterations by iteration number (iterations 20 k to
    20 k + 19 for size 20), for the blocks the run has completed: ``[{"first", "last", "return"}, ...]``."""
    blocks = {}
    for k, h in enumerate(history):
        i = int(h.get("iteration", k + 1))  # progress.csv numbers its rows from 1
        blocks.setdefault(i // size, []).append((i, h["charts/episodic_return"]))
    last = max((rows[-1][0] for rows in blocks.values()), default=-1)
    return [{"first": rows[0][0], "last": rows[-1][0], "return": float(np.mean([r for _, r in rows]))}
            for b, rows in sorted(blocks.items()) if (b + 1) * size - 1 <= last]


def read_progress(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in csv.DictReader(fh)]


def _series(run: Path):
    """The run's evaluated time series (``eval/series.npz``: t, q, cl, ...), or None before an evaluation."""
    path = run / "eval" / "series.npz"
    if not path.exists():
        return None
    with np.load(path) as found:
        return {name: found[name] for name in found.files}


def spectra(run: Path, window=(50.0, 100.0)):
    """Welch spectra over ``window`` of the controlled flow's Q/Q_ref and C_L and of the uncontrolled C_L:
    ``(frequencies f D / U_b, {"q": ..., "cl": ..., "cl_uncontrolled": ...})``, or None without a long
    enough evaluation."""
    s = _series(run)
    if s is None:
        return None
    t = s["t"]
    m = (t >= window[0]) & (t <= window[1])
    if m.sum() < 64:
        return None
    fs = 1.0 / float(t[1] - t[0])
    out = {}
    for name, series in (("q", s["q"][0, m]), ("cl", s["cl"][0, m]), ("cl_uncontrolled", s["cl"][1, m])):
        # one Hann-windowed segment over the whole window: bins of 0.02 in f D / U_b over 50 t* (the
        # series are nearly periodic, so there is little noise to average away)
        f, out[name] = welch(series - series.mean(), fs=fs, nperseg=int(m.sum()))
    return f, out


def actuation_peak(run: Path, window=(50.0, 100.0)):
    """Peak frequencies (f D / U_b) of Q and of C_L of the controlled flow, both within the shedding band
    (above it a chattering policy's actions and the jets' direct lift can outweigh the wake's), and of the
    uncontrolled C_L, and the share of Q's power above the shedding band (``q_fast_share``: the chatter)."""
    found = spectra(run, window)
    if found is None:
        return None
    f, psd = found
    band = f < SHEDDING_BAND
    return {"q_peak_st": _peak(f[band], psd["q"][band]), "cl_peak_st": _peak(f[band], psd["cl"][band]),
            "cl_uncontrolled_peak_st": _peak(f, psd["cl_uncontrolled"]),
            "q_fast_share": power_share_above(f, psd["q"], SHEDDING_BAND)}


def bias_steadiness(run: Path, window=(50.0, 100.0), running: float = 2.0, span: float = 10.0):
    """How steady the jets' bias is over ``window``: the lowest and highest value of Q/Q_ref's running mean
    over ``running`` t* and of its means over the consecutive ``span`` t* of the window, or None without an
    evaluation that covers the window."""
    s = _series(run)
    if s is None:
        return None
    t, q = s["t"], s["q"][0]
    if len(t) < 2 or t[-1] < window[1] - 1.0:
        return None
    m = (t >= window[0]) & (t <= window[1])
    k = max(1, int(round(running / float(t[1] - t[0]))))
    mean = np.convolve(q[m], np.ones(k) / k, mode="valid")
    spans = [float(q[(t >= a) & (t < a + span)].mean()) for a in np.arange(window[0], window[1] - 1e-9, span)]
    return {"running_min": float(mean.min()), "running_max": float(mean.max()),
            "span_min": min(spans), "span_max": max(spans)}


def _peak(f: np.ndarray, psd: np.ndarray) -> float:
    """The frequency of the spectrum's highest peak (f > 0), refined between bins by a parabola through the
    logarithm of the power at the peak's bin and its two neighbours."""
    k = 1 + int(np.argmax(psd[1:]))
    if k + 1 >= len(psd):
        return float(f[k])
    a, b, c = np.log(psd[k - 1:k + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c) if a - 2 * b + c != 0 else 0.0
    return float(f[k] + shift * (f[1] - f[0]))


def actuation_spectra(study: Path, runs: list[dict], path: Path) -> bool:
    """Figure: the spectra of Q/Q_ref (left) and of C_L, controlled and uncontrolled (right), of every
    evaluated run over t* in [50, 100]. Returns whether there was anything to draw."""
    found = [(r["run"], spectra(study / r["run"])) for r in runs if r.get("actuation")]
    found = [(name, s) for name, s in found if s is not None]
    if not found:
        return False
    from afc_graph.plots import pyplot

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.4))
    shown = lambda f: (f > 0) & (f <= 1.5)  # noqa: E731
    for name, (f, psd) in found:
        line, = left.semilogy(f[shown(f)], psd["q"][shown(f)], lw=0.9, label=name)
        right.semilogy(f[shown(f)], psd["cl"][shown(f)], lw=0.9, color=line.get_color(), label=name)
    f, psd = found[0][1]
    right.semilogy(f[shown(f)], psd["cl_uncontrolled"][shown(f)], lw=0.9, color="0.4", ls="--",
                   label="uncontrolled")
    for ax, what in ((left, "$Q/Q_{ref}$"), (right, "$C_L$")):
        ax.set_xlim(0, 1.5)
        ax.set_xlabel("$f D / U_b$")
        ax.set_ylabel(f"power spectral density of {what}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def collect(study: Path) -> list[dict]:
    runs = []
    for run in sorted(p for p in study.iterdir() if p.is_dir() and RUN_NAME.match(p.name)):
        if not (run / "progress.csv").exists():
            continue
        history = read_progress(run / "progress.csv")
        returns = [h["charts/episodic_return"] for h in history]
        entry = {"run": run.name, **RUN_NAME.match(run.name).groupdict(), "history": history,
                 "plateau": plateau(returns), "iterations_to_plateau": iterations_to_plateau(returns),
                 "plateau_meetings": plateau_meetings(returns),
                 "blocks": block_means(history),
                 "critic_head": _critic_head(run), "critic_explained_variance": float(np.mean(
                     [h.get("losses/explained_variance", np.nan) for h in history[-5:]]))}
        evaluation = run / "eval" / "evaluation.json"
        if evaluation.exists():
            report = json.loads(evaluation.read_text())
            entry["evaluation"] = report["windows"]
            entry["evaluated_at"] = report.get("iterations")  # the checkpoint's iteration when evaluated
            entry["actuation"] = actuation_peak(run)
            entry["bias"] = bias_steadiness(run)
        runs.append(entry)
    return runs


def _critic_head(run: Path) -> str:
    """The run's critic output ("tanh" for runs made before the choice existed, which used it)."""
    config = run / "config.json"
    return json.loads(config.read_text())["ppo"].get("critic_head", LEGACY_CRITIC_HEAD) if config.exists() else "–"


def _spread(values):
    v = [x for x in values if x is not None and np.isfinite(x)]
    return {**spread(v), "n": len(v)} if v else None


def summarise(runs: list[dict]) -> dict:
    by_policy = {}
    for r in runs:
        by_policy.setdefault(r["policy"], []).append(r)
    out = {}
    for policy, group in by_policy.items():
        matched = min(r["plateau"]["iterations"] for r in group)  # the iterations every seed has reached
        row = {"seeds": [int(r["seed"]) for r in group],
               "iterations": [r["plateau"]["iterations"] for r in group],
               "plateaued": [r["plateau"]["plateaued"] for r in group],
               "matched_iteration": matched,
               "return_at_matched": _spread([_return_at(r["history"], matched) for r in group]),
               "evaluated_at": [r["evaluated_at"] for r in group if "evaluation" in r]}
        for window in ("t10-20", "t50-100"):
            evals = [r["evaluation"][window] for r in group if window in r.get("evaluation", {})]
            if evals:
                row[window] = {
                    "drag_reduction_percent": _spread([e["drag_reduction_percent"] for e in evals]),
                    "r_D": _spread([e["r_D"] for e in evals]), "r_F": _spread([e["r_F"] for e in evals]),
                    "amp_cl": _spread([e["controlled"]["amp_cl"] for e in evals]),
                    "amp_cl_uncontrolled": _spread([e["uncontrolled"]["amp_cl"] for e in evals]),
                    "mean_q": _spread([e["controlled"]["mean_q"] for e in evals]),
                    "amp_q": _spread([e["controlled"]["amp_q"] for e in evals])}
        peaks = [r["actuation"] for r in group if r.get("actuation")]
        if peaks:
            for name, key in (("actuation_peak_st", "q_peak_st"), ("shedding_st", "cl_uncontrolled_peak_st"),
                              ("controlled_shedding_st", "cl_peak_st"), ("q_fast_share", "q_fast_share")):
                row[name] = _spread([p[key] for p in peaks])
        out[policy] = row
    return out


def _return_at(history: list[dict], iteration: int, span: int = 10) -> float:
    """The mean episodic return over the ``span`` iterations that end at ``iteration`` (1-based)."""
    rows = history[max(0, iteration - span):iteration]
    return float(np.mean([h["charts/episodic_return"] for h in rows]))


def _evaluated(r: dict) -> str:
    """When the run's evaluation was made: its iteration, marked stale if training went on since."""
    at = r.get("evaluated_at")
    if "evaluation" not in r:
        return "–"
    if at is None:
        return "?"
    return f"{at}" if at == r["plateau"]["iterations"] else f"{at} (stale)"


#: The invariance experiments' directories in a study (written by ``afc-graph invariance``).
INVARIANCE = ("permute", "reflect", "rotate", "layout_wake9", "layout_ring", "layout_random11")


def invariance(study: Path) -> dict:
    """Each invariance experiment's rows grouped by policy: the training seeds, how many checks passed,
    the largest same-state action difference and the spread of the drag figures over seeds and phases."""
    out = {}
    for name in INVARIANCE:
        path = study / name / "invariance.json"
        if not path.exists():
            continue
        groups = {}
        for row in json.loads(path.read_text()):
            groups.setdefault(row["policy"].split(",")[0].split(" ")[0].lower(), []).append(row)
        out[name] = {}
        for policy, rows in groups.items():
            entry = {"checkpoints": sorted({r["checkpoint"] for r in rows}), "checks": len(rows),
                     # the checkpoints' iterations (rows written before the field existed have none)
                     "iterations": sorted({r["iteration"] for r in rows if "iteration" in r})}
            if name.startswith("layout_"):
                entry.update(_transfer_spread(rows))
                entry["by_checkpoint"] = []
                for checkpoint in entry["checkpoints"]:
                    mine = [r for r in rows if r["checkpoint"] == checkpoint]
                    entry["by_checkpoint"].append({"run": Path(checkpoint).parent.name,
                                                   "iteration": mine[0].get("iteration", "?"),
                                                   **_transfer_spread(mine)})
            else:
                entry["passed"] = sum(bool(r["passed"]) for r in rows)
                entry["max_action_difference"] = float(max(r["max_action_difference"] for r in rows))
                entry["drag_change_percent"] = _spread([r["drag_change_percent"] for r in rows])
            out[name][policy] = entry
    return out


#: The figures of a zero-shot transfer row that are summarised over seeds and start phases.
TRANSFER = ("drag_reduction_own_percent", "drag_reduction_target_percent", "reduction_kept")


def _transfer_spread(rows: list[dict]) -> dict:
    return {k: _spread([r[k] for r in rows]) for k in TRANSFER}


def chatter(study: Path) -> dict:
    """The lines ``benchmarks/chatter.py`` wrote into ``study/chatter/*.jsonl``: the impulse responses and
    the closed loops, each with the bulk viscosity it ran at."""
    rows = []
    for path in sorted((study / "chatter").glob("*.jsonl")):
        rows += [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    rows.sort(key=lambda r: (r["scenario"], r["bulk_viscosity_ratio"]))
    return {"impulse": [r for r in rows if r["kind"] == "impulse"],
            "closed_loop": [r for r in rows if r["kind"] == "closed_loop"]}


def _number(value, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def _other_settings(row: dict) -> str:
    """The scenario overrides of a chatter.py line besides the bulk viscosity, or a dash."""
    other = {k: v for k, v in row.get("set", {}).items() if k != "bulk_viscosity_ratio"}
    return ", ".join(f"{k}={v}" for k, v in other.items()) or "–"


def _chatter_markdown(found: dict) -> list[str]:
    lines = []
    if found.get("impulse"):
        lines += ["", "The probes' response to one action (benchmarks/chatter.py): its spectrum's peak after the "
                  "pulse, the channel's antisymmetric acoustic mode c_s / (2 H), the share of the response's power "
                  "within 30% of it, and the rms of that part in consecutive 2 t* windows after the pulse:", "",
                  "| scenario | bulk viscosity ζ / ν | other settings | peak f D / U_b | c_s / (2 H) | "
                  "power near it | ringing rms |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['scenario']} | {r['bulk_viscosity_ratio']:g} | {_other_settings(r)} | "
                  f"{r['peak_st']:.2f} (bins of {r['resolution_st']:.2f}) | "
                  f"{r['acoustic_mode_st']:.2f} | {r['acoustic_power_share']:.0%} | "
                  f"{', '.join(f'{v:.3f}' for v in r['ringing_rms'])} |" for r in found["impulse"]]
    if found.get("closed_loop"):
        lines += ["", "The greedy closed loops of the checkpoints measured by benchmarks/chatter.py, at each bulk "
                  "viscosity, beside the uncontrolled flow of the same configuration:", "",
                  "| run | iteration | bulk viscosity ζ / ν | other settings | window | drag reduction % | "
                  f"C_L amplitude | ⟨Q/Q_ref⟩ | Q's power above f D / U_b = {SHEDDING_BAND:g} |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sorted(found["closed_loop"], key=lambda r: (r["checkpoint"], r["bulk_viscosity_ratio"],
                                                               _other_settings(r))):
            for w in r["windows"]:
                lines.append(f"| {Path(r['checkpoint']).parent.name} | {r['iterations']} | "
                             f"{r['bulk_viscosity_ratio']:g} | {_other_settings(r)} | "
                             f"{w['window'][0]:g}–{w['window'][1]:g} | "
                             f"{w['drag_reduction_percent']:.2f} | {_number(w['amp_cl'], '.3f')} | "
                             f"{w['mean_q']:+.4f} | {w['q_fast_share']:.1%} |")
    return lines


def _invariance_markdown(found: dict) -> list[str]:
    if not found:
        return []
    lines = ["", "Invariance experiments (closed loops of 20 t*; spread over the training seeds and start phases or "
             "permutations):", "", "| experiment | policy | checkpoints | checks passed | largest same-state action "
             "difference | drag change % (transformed vs original) |", "|---|---|---|---|---|---|"]
    for name, groups in found.items():
        if name.startswith("layout_"):
            continue
        for policy, e in groups.items():
            lines.append(f"| {name} | {policy.upper()} | {len(e['checkpoints'])} | {e['passed']} of {e['checks']} | "
                         f"{e['max_action_difference']:.2g} | {_fmt(e['drag_change_percent'], 1, 3)} |")
    layouts = [(n, g) for n, g in found.items() if n.startswith("layout_")]
    if layouts:
        lines += ["", "| zero-shot transfer to | policy | checkpoints | drag reduction % on its own layout | on the "
                  "target layout | share of the reduction kept |", "|---|---|---|---|---|---|"]
        for name, groups in layouts:
            for policy, e in groups.items():
                lines.append(f"| {name.split('_', 1)[1]} | {policy.upper()} | {len(e['checkpoints'])} | "
                             f"{_fmt(e['drag_reduction_own_percent'])} | {_fmt(e['drag_reduction_target_percent'])} | "
                             f"{_fmt(e['reduction_kept'])} |")
        lines += ["", "The same by checkpoint, [lowest, highest] over its start phases:", "",
                  "| zero-shot transfer to | run | iteration | drag reduction % on its own layout | on the target "
                  "layout | share of the reduction kept |", "|---|---|---|---|---|---|"]
        for name, groups in layouts:
            for e in groups.values():
                for c in e["by_checkpoint"]:
                    lines.append(f"| {name.split('_', 1)[1]} | {c['run']} | {c['iteration']} | "
                                 f"{_range(c['drag_reduction_own_percent'])} | "
                                 f"{_range(c['drag_reduction_target_percent'])} | {_range(c['reduction_kept'])} |")
    return lines


def _range(s) -> str:
    return f"{s['min']:.2f}–{s['max']:.2f}"


def _fmt(s, scale=1.0, digits=2):
    if s is None:
        return "–"
    if s["n"] == 1:
        return f"{s['mean'] * scale:.{digits}f}"
    return f"{s['mean'] * scale:.{digits}f} [{s['min'] * scale:.{digits}f}, {s['max'] * scale:.{digits}f}]"


def markdown(summary: dict, runs: list[dict], found: dict | None = None, chattering: dict | None = None) -> str:
    """summary.md: the runs, the policies (``summary``, from :func:`summarise`), the invariance experiments
    (``found``, from :func:`invariance`), the published results, the actuation's spectral peaks and the
    chatter measurements (``chattering``, from :func:`chatter`)."""
    lines = ["# Training study", "", "Mean over seeds, [lowest, highest] seed in brackets.", "",
             "| run | iterations | final return (last 10) | late gain / total gain | plateaued | "
             "criterion met after iterations | critic | critic's explained variance (last 5) | "
             "evaluated at iteration |", "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        p = r["plateau"]
        share = "–" if p["late_gain_share"] is None else f"{p['late_gain_share']:.1%}"
        final = _return_at(r["history"], p["iterations"])
        done = "yes" if p["plateaued"] else "no"
        lines.append(f"| {r['run']} | {p['iterations']} | {final:.2f} | {share} | {done} | "
                     f"{_stretches(r['plateau_meetings'])} | {r['critic_head']} | "
                     f"{r['critic_explained_variance']:.2g} | {_evaluated(r)} |")
    lines += ["", "Return by block of 20 iterations (mean over the block; the last five blocks each run has "
              "completed), and how many more iterations would meet the plateau criterion if the return stayed "
              "at its last-10 mean (a projection: a return that still rises pushes it back):", "",
              "| run | last blocks of 20 iterations: mean return | iterations to the plateau if flat |",
              "|---|---|---|"]
    for r in runs:
        blocks = ", ".join(f"{b['first']}–{b['last']}: {b['return']:.1f}" for b in r["blocks"][-5:]) or "–"
        more = r["iterations_to_plateau"]
        lines.append(f"| {r['run']} | {blocks} | {'–' if more is None else more} |")
    lines += ["", "Return at the iteration every seed of a policy has reached (mean over its last 10 iterations):",
              "", "| policy | seeds | iteration | return |", "|---|---|---|---|"]
    lines += [f"| {policy.upper()} | {len(row['seeds'])} | {row['matched_iteration']} | "
              f"{_fmt(row['return_at_matched'])} |" for policy, row in summary.items()]
    lines += ["", "| policy | window | drag reduction % | r_D | r_F | C_L amplitude (uncontrolled) | ⟨Q/Q_ref⟩ "
              "| Q amplitude |", "|---|---|---|---|---|---|---|---|"]
    for policy, row in summary.items():
        for window in ("t10-20", "t50-100"):
            if window in row:
                w = row[window]
                n = w["drag_reduction_percent"]["n"]  # the seeds evaluated, not the seeds started
                at = ", ".join(str(i) for i in row["evaluated_at"])
                seeds = f"{n} seed" + ("s" if n > 1 else "") + f" evaluated, at iteration{'s' if n > 1 else ''} {at}"
                lines.append(f"| {policy.upper()} ({seeds}) | {window[1:].replace('-', '–')} | "
                             f"{_fmt(w['drag_reduction_percent'])} | {_fmt(w['r_D'], 100, 1)}% | "
                             f"{_fmt(w['r_F'], 100, 1)}% | {_fmt(w['amp_cl'], 1, 3)} "
                             f"({_fmt(w['amp_cl_uncontrolled'], 1, 3)}) | {_fmt(w['mean_q'], 1, 4)} | "
                             f"{_fmt(w['amp_q'], 1, 4)} |")
    lines += _invariance_markdown(found or {})
    lines += ["", "Published, on the same benchmark:", "", "| source | drag reduction | r_D |", "|---|---|---|"]
    lines += [f"| {source} | {drag} | {r_d} |" for source, drag, r_d in PUBLISHED]
    peaks = [(k, v) for k, v in summary.items() if "actuation_peak_st" in v]
    if peaks:
        lines += ["", f"Actuation spectrum (t* ∈ [50, 100]): peak of Q(t) below f D / U_b = {SHEDDING_BAND:g} "
                  "against the controlled and the uncontrolled shedding (peaks of C_L), and the share of Q's "
                  f"power above f D / U_b = {SHEDDING_BAND:g} (actions that chatter at the control rate):", ""]
        lines += [f"- {k.upper()}: Q {_fmt(v['actuation_peak_st'], 1, 3)}, controlled shedding "
                  f"{_fmt(v['controlled_shedding_st'], 1, 3)}, uncontrolled {_fmt(v['shedding_st'], 1, 3)}; "
                  f"fast share {_fmt(v['q_fast_share'], 1, 3)}" for k, v in peaks]
    steady = [r for r in runs if r.get("bias")]
    if steady:
        lines += ["", "The jets' bias over t* ∈ [50, 100]: ⟨Q/Q_ref⟩ and the range of its running mean over 2 t* "
                  "and of its means over each 10 t*:", "",
                  "| run | evaluated at iteration | ⟨Q/Q_ref⟩ | 2 t* running mean | 10 t* means |",
                  "|---|---|---|---|---|"]
        for r in steady:
            b, mean_q = r["bias"], r["evaluation"]["t50-100"]["controlled"]["mean_q"]
            lines.append(f"| {r['run']} | {_evaluated(r)} | {mean_q:+.4f} | "
                         f"{b['running_min']:+.4f} to {b['running_max']:+.4f} | "
                         f"{b['span_min']:+.4f} to {b['span_max']:+.4f} |")
    lines += _chatter_markdown(chattering or {})
    return "\n".join(lines) + "\n"


def learning_curves(runs: list[dict], path: Path) -> None:
    from agents.figures import training_curves

    by_policy = {}
    for r in runs:
        by_policy.setdefault(r["policy"], []).append(r["history"])
    training_curves([(f"{p.upper()} ({len(h)} seed{'s' if len(h) > 1 else ''})", h) for p, h in by_policy.items()],
                    path)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", type=Path)
    args = p.parse_args(argv)
    runs = collect(args.study)
    if not runs:
        sys.exit(f"{args.study}: no runs named <policy>_s<seed> with a progress.csv")
    summary = summarise(runs)
    found = invariance(args.study)
    chattering = chatter(args.study)
    result = {"runs": {r["run"]: {**r["plateau"], "iterations_to_plateau": r["iterations_to_plateau"],
                                  "plateau_meetings": r["plateau_meetings"],
                                  "blocks": r["blocks"], "bias": r.get("bias")} for r in runs},
              "policies": summary, "invariance": found, "chatter": chattering}
    (args.study / "summary.json").write_text(json.dumps(result, indent=2, allow_nan=False))
    (args.study / "summary.md").write_text(markdown(summary, runs, found, chattering))
    learning_curves(runs, args.study / "learning_curves.png")
    actuation_spectra(args.study, runs, args.study / "actuation_spectra.png")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
