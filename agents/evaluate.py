"""Greedy evaluation of a trained policy against the uncontrolled and symmetric baselines (docs/training.md).

Writes ``evaluation.json`` and ``evaluation.md`` (mean, oscillation amplitude and improvement factors r_D, r_F
over t* in [10, 20] and [50, 100]), the figures ``timeseries.png``, ``flowfield.png`` (|u| and vorticity),
``training.png`` and the animation ``wake.gif`` (both wakes side by side with C_D(t) and Q(t)).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

import afc_graph
from afc_graph.statistics import improvement_factor, oscillation_amplitude

from .policies import to_env_action
from .ppo import load_checkpoint, policy_from_checkpoint

WINDOWS = ((10.0, 20.0), (50.0, 100.0))


#: Animation frames: one every FRAME_DT t* (a shedding period is about 3.3 t*), over the last FRAME_SPAN t*.
FRAME_DT, FRAME_SPAN = 0.25, 10.0


def rollout(env, policy, t_end: float, phase: int = 0, field_window=(50.0, 100.0), frames: bool = False):
    """Greedy closed loop in flow 0 and the uncontrolled flow in flow 1 of a 2-flow env, from bank ``phase``.

    Returns per-step series ``t, cd (2, T), cl (2, T), q (2, T)`` and the instantaneous and time-averaged
    velocity fields of the controlled flow. The average runs over ``field_window``, or over the second half
    of the run where the run ends before the window does (``u_window`` says which). With ``frames``, also
    the velocity fields of both flows every :data:`FRAME_DT` over the run's last :data:`FRAME_SPAN` t*
    (``frames`` ``(K, 2 flows, 2, nx, ny)`` float32 and their times ``frame_t``), for the animation.
    """
    if t_end < field_window[1]:
        field_window = (t_end / 2, t_end)
    env.reset_at([0, 1], [phase, phase])
    interval = env.scenario.episode.control_interval
    steps = round(t_end / interval)
    frame_every = max(1, round(FRAME_DT / interval))
    first_frame = steps - min(steps, round(FRAME_SPAN / interval))
    series = {"cd": [], "cl": [], "q": []}
    snapshots, snapshot_t = [], []
    mean_u = None
    count = 0
    for k in range(steps):
        obs = env.observe()
        with torch.no_grad():
            mean_action = torch.sigmoid(policy(obs[:1], env.edge_index)) if policy is not None else torch.full((1,), .5)
        command = torch.cat([to_env_action(mean_action), torch.zeros(1)])
        _, _, _, _, info = env.step(command)
        rec = info["record"]
        series["cd"].append(rec.drag.cpu())
        series["cl"].append(rec.lift.cpu())
        series["q"].append(rec.jet_strength.cpu() / env.flow.geometry.q_ref)
        t_now = float(info["time"][0])
        averaged = field_window[0] <= t_now <= field_window[1] + 1e-9 or (k == steps - 1 and mean_u is None)
        framed = frames and k >= first_frame and (steps - 1 - k) % frame_every == 0
        if averaged or framed or k == steps - 1:
            _, ux, uy = env.flow.macroscopic(env.state)
            both = torch.stack([ux, uy], dim=1)  # (2 flows, 2, nx, ny); after the loop: the end state
        if averaged:
            mean_u = both[0] if mean_u is None else mean_u + both[0]
            count += 1
        if framed:
            snapshots.append(both.float().cpu().numpy())
            snapshot_t.append(t_now)
    cd, cl, q = (torch.cat(series[k], dim=1).double().numpy() for k in ("cd", "cl", "q"))
    t = np.arange(1, cd.shape[1] + 1) * env.flow.config.dt
    out = {"t": t, "cd": cd, "cl": cl, "q": q, "u_now": both[0].cpu().numpy(),
           "u_mean": (mean_u / count).cpu().numpy(), "u_window": field_window}
    if frames:
        out["frames"], out["frame_t"] = np.stack(snapshots), np.array(snapshot_t)
    return out


def strict_json(obj):
    """``obj`` with every non-finite float replaced by ``None`` (strict JSON has no NaN or Infinity)."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def statistics_table(res, symmetric_cd: float) -> dict:
    t = res["t"]
    cf = np.hypot(res["cd"], res["cl"])
    table = {}
    for lo, hi in WINDOWS:
        m = (t >= lo) & (t <= hi)
        if m.sum() < 10:
            continue
        row = {}
        for name, idx in (("controlled", 0), ("uncontrolled", 1)):
            row[name] = {
                "mean_cd": float(res["cd"][idx, m].mean()), "amp_cd": oscillation_amplitude(res["cd"][idx, m]),
                "mean_cl": float(res["cl"][idx, m].mean()), "amp_cl": oscillation_amplitude(res["cl"][idx, m]),
                "mean_cf": float(cf[idx, m].mean()), "amp_cf": oscillation_amplitude(cf[idx, m]),
                "mean_q": float(res["q"][idx, m].mean()), "amp_q": oscillation_amplitude(res["q"][idx, m]),
            }
        row["symmetric"] = {"mean_cd": symmetric_cd, "mean_cf": symmetric_cd}
        c, u = row["controlled"], row["uncontrolled"]
        row["r_D"] = improvement_factor(u["mean_cd"], c["mean_cd"], symmetric_cd)
        row["r_F"] = improvement_factor(u["mean_cf"], c["mean_cf"], symmetric_cd)
        row["drag_reduction_percent"] = 100 * (u["mean_cd"] - c["mean_cd"]) / u["mean_cd"]
        table[f"t{lo:g}-{hi:g}"] = row
    return table


def markdown(table: dict, title: str) -> str:
    lines = [f"# {title}", ""]
    for window, row in table.items():
        c, u, sym = row["controlled"], row["uncontrolled"], row["symmetric"]
        lines += [f"## t* in [{window[1:].replace('-', ', ')}]", "",
                  "| case | <C_D> | C_D amp. | <C_L> | C_L amp. | <C_F> | <Q/Q_ref> |", "|---|---|---|---|---|---|---|",
                  f"| uncontrolled | {u['mean_cd']:.4f} | {u['amp_cd']:.4f} | {u['mean_cl']:+.4f} | "
                  f"{u['amp_cl']:.4f} | {u['mean_cf']:.4f} | {u['mean_q']:+.4f} |",
                  f"| controlled | {c['mean_cd']:.4f} | {c['amp_cd']:.4f} | {c['mean_cl']:+.4f} | {c['amp_cl']:.4f} | "
                  f"{c['mean_cf']:.4f} | {c['mean_q']:+.4f} |",
                  f"| symmetric | {sym['mean_cd']:.4f} | 0 | 0 | 0 | {sym['mean_cf']:.4f} | 0 |",
                  "", f"r_D = {row['r_D']:+.3f}, r_F = {row['r_F']:+.3f}, drag reduction "
                  f"{row['drag_reduction_percent']:.2f}% of the uncontrolled mean", ""]
    return "\n".join(lines)


def drag_floor(env, scenario) -> float:
    """The drag floor of the improvement factors: the scenario's ``reward.cd_min`` when set explicitly, else
    the bank's symmetric drag at the same resolution (they differ only where the scenario file says why)."""
    return env.reward_fn.cd_min if scenario.reward.kind == "relative_drag" else env.bank.symmetric_cd


def evaluate(checkpoint, out_dir, t_end: float = 100.0, phase: int = 0, device="cpu", cache_dir=None,
             compile: bool = False, animation: bool = True) -> dict:
    """Greedy rollout of ``checkpoint`` beside the uncontrolled flow; writes the report into ``out_dir``.

    ``animation``: also write ``wake.gif`` (vorticity of both wakes with C_D(t) and Q(t)).
    """
    ckpt = load_checkpoint(checkpoint)
    policy, scenario, cfg = policy_from_checkpoint(ckpt, device=device)
    env = afc_graph.make_env(scenario, num_envs=2, device=device, cache_dir=cache_dir, compile=compile)
    res = rollout(env, policy, t_end, phase, frames=animation)
    floor = drag_floor(env, scenario)
    table = statistics_table(res, floor)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"checkpoint": str(checkpoint), "policy": cfg.policy, "scenario": scenario.name,
               "cells_per_diameter": scenario.flow.cells_per_diameter, "t_end": t_end, "phase": phase,
               "training_t_end": scenario.episode.t_end, "iterations": int(ckpt["iteration"]),
               "symmetric_cd": floor, "bank_symmetric_cd": env.bank.symmetric_cd, "windows": table}
    (out / "evaluation.json").write_text(json.dumps(strict_json(summary), indent=2, allow_nan=False))
    (out / "evaluation.md").write_text(markdown(table, f"{cfg.policy.upper()} policy on {scenario.name} "
                                                       f"({scenario.flow.cells_per_diameter} cells/D)"))
    np.savez_compressed(out / "series.npz", t=res["t"], cd=res["cd"], cl=res["cl"], q=res["q"])
    from . import figures

    figures.time_series(res, floor, scenario.episode.t_end, out / "timeseries.png",
                        f"{cfg.policy.upper()} ({scenario.name})")
    figures.flow_field(env, res, out / "flowfield.png")
    if animation:
        figures.wake_animation(env, res, out / "wake.gif", f"{cfg.policy.upper()} policy")
    figures.training_curves([(cfg.policy.upper(), [ckpt["history"]])], out / "training.png")
    return summary
