"""The jet-response case, the ringing measure and the statistics they use."""

import numpy as np
import pytest

from afc_graph import validation
from afc_graph.solver import CylinderFlow, SolverConfig
from afc_graph.solver.bank import BankSettings, generate
from afc_graph.statistics import high_frequency_rms, strouhal


def test_high_frequency_rms_keeps_only_what_lies_above_the_cutoff():
    t = np.arange(20000) * 0.005
    slow, fast = np.sin(2 * np.pi * 0.3 * t), 0.02 * np.sin(2 * np.pi * 4.7 * t)
    assert high_frequency_rms(t, 3.2 + slow + fast, 0.9) == pytest.approx(0.02 / np.sqrt(2), rel=1e-3)
    assert high_frequency_rms(t, 3.2 + slow, 0.9) < 1e-4
    assert high_frequency_rms(t[:-77], 3.2 + slow[:-77] + fast[:-77], 0.9) == pytest.approx(0.02 / np.sqrt(2), rel=1e-2)


def test_strouhal_from_both_crossings_needs_only_one_and_a_half_periods():
    t = np.arange(1700) * 0.005  # 8.5 t*: 1.5 periods of St = 0.3 after the first half period
    lift = np.sin(2 * np.pi * 0.3 * t + 0.4)
    short = t < 5.5
    assert np.isnan(strouhal(t[short], lift[short]))  # one upward crossing
    assert strouhal(t[short], lift[short], both=True) == pytest.approx(0.3, rel=1e-3)


@pytest.fixture(scope="module")
def coarse():
    cfg = SolverConfig(cells_per_diameter=10)
    bank = generate(cfg, BankSettings(warmup=30, stats_window=10, symmetric_time=2, n_phases=4), compile=True)
    return CylinderFlow(cfg, compile=True), bank


def test_jet_response_without_jets_is_the_uncontrolled_flow(coarse):
    flow, bank = coarse
    r = validation.jet_response(flow, bank, 0.0, t_end=6.0, window=(2.0, 6.0))
    assert r["jet_delta_cd"] == 0.0 and r["jet_mean_cd"] == r["jet_uncontrolled_mean_cd"]
    assert r["jet_mean_cd"] == pytest.approx(bank.uncontrolled["mean_cd"], rel=0.02)


def test_blowing_from_the_upper_jet_pushes_the_cylinder_down_and_the_window_is_checked(coarse):
    flow, bank = coarse
    up = validation.jet_response(flow, bank, 0.05, t_end=6.0, window=(2.0, 6.0))
    down = validation.jet_response(flow, bank, -0.05, t_end=6.0, window=(2.0, 6.0))
    base = bank.uncontrolled["mean_cl"]
    # the jets' lift is the largest effect of constant jets (about -1.3 per 0.05 U_b D at this grid)
    assert up["jet_mean_cl"] - base < -0.5 < 0.5 < down["jet_mean_cl"] - base
    assert up["jet_delta_cd"] != 0.0 and np.isfinite(up["jet_strouhal"])
    with pytest.raises(ValueError, match="window"):
        validation.jet_response(flow, bank, 0.05, t_end=6.0, window=(5.0, 7.0))


def test_ringing_is_measured_on_the_bank_series(coarse):
    _, bank = coarse
    cd = bank.series[0].double().numpy()
    t = (np.arange(cd.size) + 1) * bank.config.dt
    assert validation.ringing_rms(bank) == high_frequency_rms(t, cd, 3 * bank.uncontrolled["strouhal"])
    assert 0.0 < validation.ringing_rms(bank) < 0.1
