"""Validation of the solver against the reference numbers of SPEC.md section 2.

``validate(...)`` runs the uncontrolled case (perturbed Poiseuille start, warm-up,
statistics window), the symmetric steady case and a jet-flux measurement, and
returns one flat dict (the JSON object that ``afc-graph validate`` prints).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from .solver import CylinderFlow, FlowState, SolverConfig
from .solver.bank import BankSettings, StartBank, generate
from .solver.lattice import momentum

REFERENCE = {"mean_cd": 3.205, "strouhal": 0.300, "cl_amplitude": 1.05, "symmetric_cd": 2.933}
#: Relative tolerances of the accuracy bar (issue 2).
BAR = {"mean_cd": 0.01, "strouhal": 0.01, "cl_amplitude": 0.03, "symmetric_cd": 0.01, "jet_flux_error": 0.01}


def box_mass_flux(flow: CylinderFlow, state: FlowState, box) -> torch.Tensor:
    """Net mass outflow ``(B,)`` (U_b D units) through the faces of a rectangle of cell faces.

    ``box = (i0, i1, j0, j1)`` in lattice face coordinates: the faces ``x = i0, x = i1,
    y = j0, y = j1``. Face values of the momentum density are averages of the two
    adjacent nodes; faces touching a solid node carry no flux.
    """
    i0, i1, j0, j1 = box
    f = state.populations
    jx, jy = momentum(f)
    fluid = (~flow._solid).to(f.dtype)
    jx, jy = jx * fluid, jy * fluid

    def face_x(i):  # flux in +x through x = i, rows j0..j1-1
        both = fluid[i - 1, j0:j1] * fluid[i, j0:j1]
        return (0.5 * (jx[:, i - 1, j0:j1] + jx[:, i, j0:j1]) * both).sum(-1)

    def face_y(j):  # flux in +y through y = j, columns i0..i1-1
        both = fluid[i0:i1, j - 1] * fluid[i0:i1, j]
        return (0.5 * (jy[:, i0:i1, j - 1] + jy[:, i0:i1, j]) * both).sum(-1)

    out = face_x(i1) - face_x(i0) + face_y(j1) - face_y(j0)
    return out / (flow.config.lattice_velocity * flow.geometry.n)


def measure_jet_flux(flow: CylinderFlow, state: FlowState, q1: float, duration: float = 1.0) -> dict:
    """Mass flux through a control surface around the upper jet, for jet command ``q1``.

    Two copies of the flow run side by side from ``state`` (first flow of the batch):
    jets at ``q1`` and jets off. The difference of their net outflow through a box
    enclosing the upper half of the cylinder (x in x_c -+ 0.8 D, y in [y_c, y_c + 0.9 D])
    is the upper jet's flux; the shared cross flow cancels. Averaged over the second
    half of ``duration`` (after the smoothing transient).
    """
    g = flow.geometry
    xc, yc = g.cylinder_centre
    box = (round(xc - 0.8 * g.n), round(xc + 0.8 * g.n), round(yc), round(yc + 0.9 * g.n))
    pair = FlowState(state.populations[:1].repeat(2, 1, 1, 1), state.jet_strength[:1].repeat(2) * 0,
                     state.step[:1].repeat(2))
    command = torch.tensor([q1, 0.0], dtype=flow.dtype, device=flow.device)
    chunk = max(1, flow.config.steps_for(duration) // 40)
    samples = []
    for k in range(40):
        pair, _ = flow.advance(pair, command, chunk)
        if k >= 20:
            flux = box_mass_flux(flow, pair, box)
            samples.append(float(flux[0] - flux[1]))
    measured = float(np.mean(samples))
    return {"jet_flux_command": q1, "jet_flux_measured": measured, "jet_flux_error": abs(measured / q1 - 1.0)}


def validate(resolution: int, t_end: float = 70.0, window: float = 20.0, device="cpu", compile: bool = False,
             lattice_velocity: float | None = None, progress=None) -> tuple[dict, StartBank]:
    """Run the validation cases at ``resolution`` cells per diameter.

    ``t_end`` is the simulated time of the uncontrolled run, of which the last
    ``window`` t* give the statistics. Returns the result dict and the start bank
    made on the way (so callers can cache it).
    """
    kw = {} if lattice_velocity is None else {"lattice_velocity": lattice_velocity}
    config = SolverConfig(cells_per_diameter=resolution, **kw)
    if not t_end > window > 0:
        raise ValueError(f"validate: need t_end > window > 0, got t_end={t_end}, window={window}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    settings = BankSettings(warmup=t_end - window, stats_window=window)
    bank = generate(config, settings, device=device, progress=progress, compile=compile)
    flow = CylinderFlow(config, device=device, compile=compile)
    q_max = 0.067 * flow.geometry.q_ref
    jet = measure_jet_flux(flow, bank.initial_state(flow, [0]), q_max)
    result = {
        "cells_per_diameter": resolution,
        "lattice_velocity": config.lattice_velocity,
        "nodes": flow.nx * flow.ny,
        "t_end": t_end,
        "window": window,
        **{k: bank.uncontrolled[k] for k in ("mean_cd", "cd_max", "cd_amplitude", "cl_max", "cl_amplitude",
                                             "mean_cl", "strouhal")},
        "symmetric_cd": bank.symmetric_cd,
        **jet,
        "wall_s": time.perf_counter() - wall0,
        "cpu_s": time.process_time() - cpu0,
        "device": str(flow.device),
    }
    result["relative_error"] = {k: result[k] / v - 1.0 for k, v in REFERENCE.items()}
    result["meets_bar"] = all(abs(result["relative_error"][k]) <= BAR[k] for k in REFERENCE) and \
        result["jet_flux_error"] <= BAR["jet_flux_error"]
    return result, bank
