"""The shipped accuracy table and the warning for runs on a grid that misses the bar."""

import warnings

import pytest

from afc_graph import accuracy, load_scenario
from afc_graph.scenario import FAST_GRID
from afc_graph.solver import SolverConfig


def test_the_rl_grids_are_measured_and_their_misses_are_named():
    errors = accuracy.measured_errors(load_scenario("cylinder11", flow=FAST_GRID).solver_config())
    assert errors is not None and set(accuracy.BAR) <= set(errors)
    missed = accuracy.misses(errors)
    assert "mean_cd" in missed and "jet_flux_error" not in missed  # 10 cells/D: drag about 8% high
    # the scenarios' refined grid misses only the maximum lift, as the solver's uniform default does
    assert set(accuracy.misses(accuracy.measured_errors(load_scenario("cylinder11").solver_config()))) == {"cl_max"}


def test_the_default_configuration_is_measured_with_its_lift_just_outside_the_bar():
    errors = accuracy.measured_errors(SolverConfig())
    assert set(accuracy.misses(errors)) == {"cl_max"}


def test_a_run_on_an_inaccurate_grid_warns_once_naming_its_errors(monkeypatch):
    monkeypatch.setattr(accuracy, "_WARNED", set())
    config = load_scenario("cylinder11", flow=FAST_GRID).solver_config()
    with pytest.warns(accuracy.AccuracyWarning, match=r"misses the accuracy bar .*mean_cd \+\d+\.\d%"):
        accuracy.warn_if_inaccurate(config)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        accuracy.warn_if_inaccurate(config)  # once per configuration
    with pytest.warns(accuracy.AccuracyWarning, match="has not been measured"):
        accuracy.warn_if_inaccurate(SolverConfig(cells_per_diameter=12))
