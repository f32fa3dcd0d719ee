"""Validation of the solver against the reference numbers in docs/validation.md.

``validate(...)`` runs the uncontrolled case (perturbed Poiseuille start, warm-up,
statistics window), the symmetric steady case and a jet-flux measurement, and
returns one flat dict (the JSON object that ``afc-graph validate`` prints).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from .accuracy import RINGING_BAR, misses
from .solver import CylinderFlow, FlowState, SolverConfig
from .solver.bank import BankSettings, StartBank, generate
from .solver.flow import diverged_stage
from .solver.lattice import momentum
from .statistics import high_frequency_rms, oscillation_amplitude, strouhal

#: Reference values: Rabault et al. 2019 (incompressible FEniCS, same geometry) for the mean drag, the
#: Strouhal number and the symmetric drag; Schaefer & Turek's 2D-2 benchmark (bounds 0.99-1.01) for the
#: maximum lift (the FEniCS run's lift amplitude, about 1.05, lies above those bounds by its mesh error).
REFERENCE = {"mean_cd": 3.205, "strouhal": 0.300, "cl_max": 1.00, "symmetric_cd": 2.933}



def box_mass_flux(flow: CylinderFlow, state: FlowState, box) -> torch.Tensor:
    """Net mass outflow ``(B,)`` (U_b D units) through the faces of a rectangle of cell faces.

    ``box = (i0, i1, j0, j1)`` in lattice face coordinates: the faces ``x = i0, x = i1,
    y = j0, y = j1``. Face values of the momentum density are averages of the two
    adjacent nodes; faces touching a solid node carry no flux.
    """
    i0, i1, j0, j1 = box
    f = flow.finest(state)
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


def box_mass(flow: CylinderFlow, state: FlowState, box) -> torch.Tensor:
    """Fluid mass ``(B,)`` inside ``box`` (same face coordinates as :func:`box_mass_flux`), lattice units."""
    i0, i1, j0, j1 = box
    rho = flow.finest(state).sum(1)
    return (rho[:, i0:i1, j0:j1] * (~flow._solid[i0:i1, j0:j1]).to(rho.dtype)).sum((-2, -1))


def measure_jet_flux(flow: CylinderFlow, state: FlowState, q1: float, duration: float = 1.0,
                     settle: float = 0.5) -> dict:
    """Mass flux of the upper jet for jet command ``q1``, measured two ways over ``duration`` t*.

    Two copies of the flow run side by side from ``state`` (first flow of the batch), jets at
    ``q1`` and jets off, first for ``settle`` t* (the smoothing transient). Then, every step:

    * ``jet_flux_measured``: the mass entering the fluid through the upper jet's links, counted
      from the populations (incoming minus outgoing, :meth:`CylinderFlow.jet_mass_flux`) -- the
      flux through the jet itself, including what the interpolated bounce-back leaks;
    * ``box_flux_measured``: the control-volume balance of a box around the upper half of the
      cylinder (x in x_c -+ 0.8 D, y in [y_c, y_c + 0.9 D]): outflow through its faces plus the
      change of the mass stored inside, jets-on minus jets-off (the shared cross flow cancels).
      It also counts the leakage of the bare wall inside the box, and the face fluxes are
      interpolated, so it is the looser of the two.
    """
    g = flow.geometry
    xc, yc = g.cylinder_centre
    box = (round(xc - 0.8 * g.n), round(xc + 0.8 * g.n), round(yc), round(yc + 0.9 * g.n))
    one = state.populations[:1]
    pair = FlowState(one.repeat(2, *[1] * (one.dim() - 1)), state.jet_strength[:1].repeat(2) * 0,
                     state.step[:1].repeat(2))
    command = torch.tensor([q1, 0.0], dtype=flow.dtype, device=flow.device)
    pair, _ = flow.advance(pair, command, flow.config.steps_for(settle))
    steps = flow.config.steps_for(duration)
    mass0 = box_mass(flow, pair, box).double()
    outflow = torch.zeros(2, dtype=torch.float64, device=flow.device)
    through_jet = 0.0
    face_flux = box_mass_flux(flow, pair, box).double()
    for k in range(steps):
        applied = replace(pair, jet_strength=flow.applied_strength(pair.jet_strength, command))
        through_jet += float(flow.jet_mass_flux(applied)[0, 0])
        pair, _ = flow.advance(pair, command, 1, check=k == steps - 1)
        before, face_flux = face_flux, box_mass_flux(flow, pair, box).double()
        outflow += 0.5 * (before + face_flux)
    # face fluxes are per step of the finest block; a solver step is `substeps` of them
    stored = (box_mass(flow, pair, box).double() - mass0) / (flow.config.lattice_velocity * g.n * flow.substeps)
    box_flux = (outflow + stored) / steps
    measured, boxed = through_jet / steps, float(box_flux[0] - box_flux[1])
    return {"jet_flux_command": q1, "jet_flux_measured": measured, "jet_flux_error": abs(measured / q1 - 1.0),
            "box_flux_measured": boxed, "box_flux_error": abs(boxed / q1 - 1.0)}


#: Converged values of the jet-response case at Q_1 = 0.05: our 80 cells/D run (U = 0.03, bulk viscosity
#: ratio 10; ``afc-graph validate --resolution 80 --jets 0.05``, 2026-12-15,
#: benchmarks/results/validation_n80_bulk10_2026-12-15.json).
JET_REFERENCE = {"jet_mean_cd": 3.1054, "jet_mean_cl": -1.6859, "jet_strouhal": 0.3089}
#: The jet-response case: jets switched on at bank phase 0, statistics over this window (t*).
JET_CASE_END = 18.31
JET_CASE_WINDOW = (11.86, 18.31)


def jet_response(flow: CylinderFlow, bank: StartBank, q1: float, t_end: float = JET_CASE_END,
                 window: tuple[float, float] = JET_CASE_WINDOW, progress=None) -> dict:
    """The flow's response to constant jets: command ``Q_1 = q1`` (U_b D units) from bank phase 0.

    Two flows start from phase 0 side by side, one with the jets commanded to ``q1`` at t = 0
    (upper jet blowing for ``q1 > 0``, lower jet sucking; the applied strength follows the usual
    smoothing) and one uncontrolled. Over ``window`` the result gives, for the controlled flow,
    ``jet_mean_cd``, ``jet_mean_cl``, ``jet_cl_amplitude``, ``jet_strouhal`` (zero crossings both
    ways: the window holds about two periods) and ``jet_delta_cd``, its ⟨C_D⟩ minus the uncontrolled
    flow's over the same window.
    """
    lo, hi = window
    if not 0.0 <= lo < hi <= t_end:
        raise ValueError(f"jet_response: need 0 <= window start < window end <= t_end, got {window}, t_end={t_end}")
    state = bank.initial_state(flow, [0, 0])
    command = torch.tensor([q1, 0.0], dtype=flow.dtype, device=flow.device)
    dt = flow.config.dt
    total = flow.config.steps_for(t_end)
    per_chunk = flow.config.steps_for(1.0)
    drag, lift, done = [], [], 0
    while done < total:
        n = min(per_chunk, total - done)
        state, rec = flow.advance(state, command, n)
        drag.append(rec.drag.double().cpu())
        lift.append(rec.lift.double().cpu())
        done += n
        if progress:
            progress("jets", done * dt, total * dt)
    t = torch.arange(1, total + 1, dtype=torch.float64) * dt
    keep = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    cd, cl, t = torch.cat(drag, 1)[:, keep].numpy(), torch.cat(lift, 1)[:, keep].numpy(), t[keep].numpy()
    return {
        "jet_command": q1,
        "jet_window": [lo, hi],
        "jet_mean_cd": float(cd[0].mean()),
        "jet_mean_cl": float(cl[0].mean()),
        "jet_cl_amplitude": oscillation_amplitude(cl[0]),
        "jet_strouhal": strouhal(t, cl[0], both=True),
        "jet_delta_cd": float(cd[0].mean() - cd[1].mean()),
        "jet_uncontrolled_mean_cd": float(cd[1].mean()),
    }


def validate(resolution: int, t_end: float = 70.0, window: float = 20.0, device="cpu", compile: bool = False,
             lattice_velocity: float | None = None, progress=None,
             symmetric_time: float = 60.0, jets: float | None = None,
             overrides: dict | None = None) -> tuple[dict, StartBank]:
    """Run the validation cases at ``resolution`` cells per diameter.

    ``t_end`` is the simulated time of the uncontrolled run, of which the last
    ``window`` t* give the statistics. The symmetric case runs ``symmetric_time`` t*
    (default 60, longer than the RL banks' 40: its start-up sound has died out by
    50 t*) and averages the last 10%. Returns the result dict and the start bank
    made on the way (so callers can cache it). ``jets``, when given, adds the jet-response case
    (:func:`jet_response`) at command ``Q_1 = jets``; ``overrides`` are further
    :class:`SolverConfig` fields.
    """
    kw = {} if lattice_velocity is None else {"lattice_velocity": lattice_velocity}
    config = SolverConfig(**{"cells_per_diameter": resolution, **kw, **(overrides or {})})
    if not t_end > window > 0:
        raise ValueError(f"validate: need t_end > window > 0, got t_end={t_end}, window={window}")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    settings = BankSettings(warmup=t_end - window, stats_window=window, symmetric_time=symmetric_time)
    bank = generate(config, settings, device=device, progress=progress, compile=compile)
    flow = CylinderFlow(config, device=device, compile=compile)
    q_max = 0.067 * flow.geometry.q_ref
    with diverged_stage("validation"):
        jet = measure_jet_flux(flow, bank.initial_state(flow, [0]), q_max)
        if jets is not None:
            jet.update(jet_response(flow, bank, jets, progress=progress))
    result = {
        "cells_per_diameter": resolution,
        "lattice_velocity": config.lattice_velocity,
        "nodes": int(np.prod(flow.population_shape)) // 9,
        "t_end": t_end,
        "window": window,
        **{k: bank.uncontrolled[k] for k in ("mean_cd", "cd_max", "cd_amplitude", "cl_max", "cl_amplitude",
                                             "mean_cl", "strouhal")},
        "cd_ringing_rms": ringing_rms(bank),
        "symmetric_cd": bank.symmetric_cd,
        **jet,
        "wall_s": time.perf_counter() - wall0,
        "cpu_s": time.process_time() - cpu0,
        "device": str(flow.device),
    }
    if overrides:
        result["set"] = dict(overrides)
    result["relative_error"] = relative_errors(result)
    result["misses_bar"] = misses(result["relative_error"])
    result["meets_bar"] = not result["misses_bar"] and jets is not None
    lo, hi = RINGING_BAR["cd_max"]
    result["meets_ringing_bar"] = (result["cd_ringing_rms"] <= RINGING_BAR["cd_ringing_rms"]
                                   and lo <= result["cd_max"] <= hi)
    return result, bank


def relative_errors(result: dict) -> dict:
    """Signed relative errors of a :func:`validate` result against :data:`REFERENCE` and, where the jet case
    ran, :data:`JET_REFERENCE`; the jet-flux error as it is (already relative to the command)."""
    out = {k: result[k] / v - 1.0 for k, v in REFERENCE.items()}
    out.update({k: result[k] / v - 1.0 for k, v in JET_REFERENCE.items() if k in result})
    out["jet_flux_error"] = result["jet_flux_error"]
    return out


def ringing_rms(bank: StartBank) -> float:
    """Rms of the bank's uncontrolled C_D above three times its shedding frequency (see :data:`RINGING_BAR`)."""
    cd = bank.series[0].double().numpy()
    t = (np.arange(cd.size) + 1) * bank.config.dt
    return high_frequency_rms(t, cd, 3.0 * bank.uncontrolled["strouhal"])
