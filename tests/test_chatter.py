"""The chatter benchmark's measurements: Q's power above the shedding band, and the jets' acoustic ringing."""

import numpy as np
import pytest

import afc_graph

from .conftest import FAST, TEST_BANK, benchmark


@pytest.fixture(scope="module")
def chatter():
    return benchmark("chatter")


def test_fast_share_is_the_power_above_the_shedding_band(chatter):
    t = np.arange(0, 50, 0.003)
    slow, fast = 0.03 * np.sin(2 * np.pi * 0.3 * t), 0.01 * np.sin(2 * np.pi * 2.0 * t)
    assert chatter.fast_share(t, slow + fast) == pytest.approx(0.1, abs=0.005)  # 0.01² / (0.03² + 0.01²)
    assert chatter.fast_share(t, slow) < 1e-4
    assert chatter.fast_share(t, fast) > 0.999


def _impulse(chatter, ratio: float) -> dict:
    env = afc_graph.make_env("cylinder11", num_envs=2, flow={**FAST, "bulk_viscosity_ratio": ratio}, bank=TEST_BANK)
    return chatter.impulse_response(env, delta=0.05, t_end=8.0)


def test_the_jets_ring_the_channels_antisymmetric_acoustic_mode_and_bulk_viscosity_damps_it(chatter):
    plain, damped = _impulse(chatter, 1.0), _impulse(chatter, 40.0)
    # without acoustic damping the response to one interval of jets is mostly the acoustic mode, a little
    # below the channel's cut-on frequency c_s / (2 H) (the mode is trapped at the cylinder)
    mode = plain["acoustic_mode_st"]
    assert mode == pytest.approx(1 / (np.sqrt(3) * FAST["lattice_velocity"]) / (2 * 4.1), rel=0.02)
    assert 0.85 * mode < plain["peak_st"] < mode
    assert plain["acoustic_power_share"] > 0.6
    ring = plain["ringing_rms"]
    assert ring[0] > ring[1] > ring[2] > 0.4 * ring[0]  # it lasts: under 60% decay over 4 t*
    # the bulk viscosity damps sound only: the ringing decays faster and holds less of the response
    decay = damped["ringing_rms"][2] / damped["ringing_rms"][0]
    assert decay < 0.8 * ring[2] / ring[0]
    assert damped["acoustic_power_share"] < 0.6 * plain["acoustic_power_share"]


def test_bad_arguments_are_refused(chatter, tmp_path):
    for argv in (["x.pt", "--delta", "0"], ["x.pt", "--t-end", "5"], ["x.pt", "--no-impulse", "--impulse-only"]):
        with pytest.raises(SystemExit):
            chatter.main(argv)
