"""The test of why a policy chatters: the jets' sound in the channel, and the closed loop with it damped.

Two measurements, one JSON line each.

``impulse``, once per scenario of the checkpoints: two uncontrolled flows from bank phase 0; flow 1 gets the
jets at ``--delta`` (an action, in [-1, 1]) for one control interval, then none. The difference of the two
flows' probe observations, per unit of action, is the response the policy sees to one action. The line gives
its spectrum's peak after the pulse (the frequency ``f D / U_b`` at which it rings), the frequency
``c_s / (2 H)`` of the channel's first transverse acoustic mode (antisymmetric about the centre line, as the jets are;
``c_s = 1 / (sqrt(3) U)`` in ``U_b`` units) and the peak and share of the response's power within 30% of it,
and, in consecutive windows of 2 t* after the pulse, the rms over every probe of that band's part of the
response (the ringing: how fast it decays) and of the whole response sampled as the policy samples it (at the
end of each interval).

``closed_loop``: the greedy closed loop of each checkpoint beside the uncontrolled flow, as ``afc-graph
evaluate`` runs it (``agents.evaluate.rollout``), over t* in [0, ``--t-end``]: per window, the drag
reduction, the C_L amplitude and the share of Q's power above ``f D / U_b = 1`` (the chatter, as
``benchmarks/study_summary.py`` measures it).

``--set FIELD=VALUE`` runs both on another solver configuration than the checkpoint's (its own start bank is
generated once): ``bulk_viscosity_ratio`` damps sound and leaves the flow's vortical part almost unchanged
(docs/validation.md, "Sound"), so a chatter that goes with it goes through sound.

    python benchmarks/chatter.py docs/experiments/study/gcn_s2/checkpoint.pt --t-end 100
    python benchmarks/chatter.py docs/experiments/study/gcn_s2/checkpoint.pt --t-end 100 --set bulk_viscosity_ratio=40
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
from scipy.signal import welch

import afc_graph
from afc_graph.cli import parse_override
from afc_graph.scenario import scenario_from_dict
from afc_graph.statistics import SHEDDING_BAND, oscillation_amplitude, power_share_above
from agents.evaluate import rollout, strict_json
from agents.ppo import load_checkpoint, policy_from_checkpoint

#: Half-width of the band around the acoustic mode's frequency whose part of the response is "the ringing"
ACOUSTIC_BAND = 0.3
#: t* of the windows after the pulse over which the response's rms is given
RMS_WINDOW = 2.0


def fast_share(t: np.ndarray, q: np.ndarray) -> float:
    """Share of the power of Q(t) above :data:`SHEDDING_BAND` (one Hann-windowed segment over the series)."""
    f, psd = welch(q - q.mean(), fs=1.0 / float(t[1] - t[0]), nperseg=len(q))
    return power_share_above(f, psd, SHEDDING_BAND)


def impulse_response(env, delta: float = 0.05, t_end: float = 8.0) -> dict:
    """Probe response of the 2-flow ``env`` to one control interval of jets at action ``delta`` (module doc)."""
    env.reset_at([0, 1], [0, 0])
    flow, per = env.flow, env.steps_per_action
    steps = round(t_end / flow.config.dt)
    state, rows = env.state, []
    for k in range(steps):
        q = torch.tensor([0.0, delta if k < per else 0.0], dtype=env.dtype, device=env.device) * env.max_strength
        state, _ = flow.advance(state, q, 1)
        p = flow.probe_pressure(state, env.stencil)
        rows.append(((p[1] - p[0]) / env.scenario.observation.pressure_scale / delta).double().cpu().numpy())
    r = np.stack(rows)  # (steps, N): observation change per unit action, every solver step
    after = r[per:] - r[per:].mean(0)
    spectrum = np.fft.rfft(after * np.hanning(len(after))[:, None], axis=0)
    power = (np.abs(spectrum) ** 2).sum(1)
    f = np.fft.rfftfreq(len(after), flow.config.dt)
    geo, u = flow.geometry, flow.config.lattice_velocity
    mode = 1.0 / (math.sqrt(3.0) * u) / (2.0 * geo.channel_height)
    band = (f > (1 - ACOUSTIC_BAND) * mode) & (f < (1 + ACOUSTIC_BAND) * mode)
    ringing = np.fft.irfft(np.where(band[:, None], np.fft.rfft(after, axis=0), 0), n=len(after), axis=0)
    span = round(RMS_WINDOW / flow.config.dt)
    sampled = r[2 * per - 1::per]  # what the policy sees after the pulse: the end of each control interval
    return {"peak_st": float(f[1 + int(np.argmax(power[1:]))]), "resolution_st": float(f[1]),
            "acoustic_mode_st": mode, "acoustic_peak_st": float(f[band][np.argmax(power[band])]),
            "acoustic_power_share": float(power[band].sum() / power[1:].sum()),
            "after_pulse": [[k * RMS_WINDOW, (k + 1) * RMS_WINDOW] for k in range(len(after) // span)],
            "ringing_rms": _window_rms(ringing, span),
            "sampled_rms": _window_rms(sampled, round(RMS_WINDOW / env.scenario.episode.control_interval))}


def _window_rms(x: np.ndarray, span: int) -> list[float]:
    """Root mean square of ``x`` over each whole window of ``span`` rows."""
    return [float(np.sqrt((x[k * span:(k + 1) * span] ** 2).mean())) for k in range(len(x) // span)]


def closed_loop_stats(res: dict, windows) -> list[dict]:
    """Per window of ``agents.evaluate.rollout``'s series: drag reduction, C_L amplitude, Q's fast share."""
    t, out = res["t"], []
    for lo, hi in windows:
        m = (t >= lo) & (t <= hi)
        cd_c, cd_u = res["cd"][0, m].mean(), res["cd"][1, m].mean()
        out.append({"window": [lo, hi], "drag_reduction_percent": float(100 * (cd_u - cd_c) / cd_u),
                    "mean_cd": float(cd_c), "amp_cl": oscillation_amplitude(res["cl"][0, m]),
                    "mean_q": float(res["q"][0, m].mean()), "q_fast_share": fast_share(t[m], res["q"][0, m])})
    return out


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoints", nargs="+", type=Path)
    p.add_argument("--t-end", type=float, default=100.0, help="t* of each closed loop (default 100)")
    p.add_argument("--delta", type=float, default=0.05, help="action of the impulse, in (0, 1] (default 0.05)")
    p.add_argument("--set", action="append", default=[], type=parse_override, metavar="FIELD=VALUE",
                   help="scenario override for both measurements (e.g. bulk_viscosity_ratio=40); repeatable")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--no-impulse", action="store_true", help="only the closed loops")
    what.add_argument("--impulse-only", action="store_true",
                      help="only the impulse responses, one per scenario of the checkpoints")
    p.add_argument("--out", type=Path, help="also append the JSON lines to this file")
    args = p.parse_args(argv)
    if not 0 < args.delta <= 1:
        p.error(f"--delta: got {args.delta}; allowed: a number in (0, 1]")
    if not 20 <= args.t_end <= 1000:
        p.error(f"--t-end: got {args.t_end}; allowed: t* in [20, 1000]")
    windows = [(10.0, 20.0)] + ([(50.0, min(100.0, args.t_end))] if args.t_end >= 60 else [])
    rows = []

    def emit(row):
        line = json.dumps(strict_json(row))
        print(line, flush=True)
        if args.out:
            with open(args.out, "a") as fh:
                fh.write(line + "\n")
        rows.append(row)

    measured = set()  # the scenarios (as configured) whose impulse response is written: once each
    for path in args.checkpoints:
        ckpt = load_checkpoint(path)
        policy, scenario, cfg = policy_from_checkpoint(ckpt)
        if args.set:
            scenario = scenario_from_dict(ckpt["scenario"], source=f"{path}: --set", overrides=dict(args.set))
        env = afc_graph.make_env(scenario, num_envs=2)
        common = {"bench": "chatter", "scenario": scenario.name, "set": dict(args.set),
                  "bulk_viscosity_ratio": env.flow.config.bulk_viscosity_ratio}
        key = json.dumps(scenario.to_dict(), sort_keys=True, default=str)
        if key not in measured and not args.no_impulse:
            measured.add(key)
            emit({**common, "kind": "impulse", "delta": args.delta, **impulse_response(env, args.delta)})
        if args.impulse_only:
            continue
        res = rollout(env, policy, args.t_end)
        emit({**common, "kind": "closed_loop", "checkpoint": str(path), "policy": cfg.policy,
              "iterations": int(ckpt["iteration"]), "t_end": args.t_end,
              "windows": closed_loop_stats(res, windows)})
    return rows


if __name__ == "__main__":
    main()
