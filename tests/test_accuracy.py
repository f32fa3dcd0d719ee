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
    # the scenarios' grid (a 40 cells/D box, the incompressible equilibrium, bulk viscosity 20) meets the whole
    # bar, the ringing and C_D,max bounds included; the full-height strips with the standard equilibrium miss
    # only the maximum lift, as the solver's uniform default does
    shipped = load_scenario("cylinder11").solver_config()
    assert shipped.box and shipped.equilibrium == "incompressible"
    entry = accuracy.measured(shipped)
    assert accuracy.misses(entry["errors"]) == {}
    low, high = accuracy.RINGING_BAR["cd_max"]
    assert entry["cd_ringing_rms"] <= accuracy.RINGING_BAR["cd_ringing_rms"] and low <= entry["cd_max"] <= high
    strips = {"equilibrium": "compressible", "refinement_ends": [5.0, 10.0], "refinement_box": [],
              "bulk_viscosity_ratio": 10.0}
    standard = load_scenario("cylinder11", flow=strips).solver_config()
    assert set(accuracy.misses(accuracy.measured_errors(standard))) == {"cl_max"}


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


def _accuracy_cost_module():
    import importlib.util
    import sys
    from pathlib import Path

    benchmarks = Path(__file__).resolve().parents[1] / "benchmarks"
    sys.path.insert(0, str(benchmarks))  # it imports solver_throughput beside it
    try:
        spec = importlib.util.spec_from_file_location("accuracy_cost", benchmarks / "accuracy_cost.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(benchmarks))
    return module, benchmarks.parent


def test_the_shipped_table_is_what_the_committed_results_say(tmp_path):
    """``afc_graph/accuracy.json`` is written from the raw results by the benchmark; a result added to the
    docs but not to the table (or a table edited by hand) fails here. Each configuration appears once: the
    table is looked up by the full configuration, so a second entry would never be read."""
    import json

    bench, root = _accuracy_cost_module()
    shipped = json.loads((root / "afc_graph" / "accuracy.json").read_text())
    sources = shipped["source"].split("--results ", 1)[1].split()
    bench.main(["--results", *[str(root / s) for s in sources], "--table", str(tmp_path / "table.json")])
    assert json.loads((tmp_path / "table.json").read_text())["configurations"] == shipped["configurations"]
    keys = [json.dumps({**SolverConfig().to_dict(), **c["config"]}, sort_keys=True) for c in shipped["configurations"]]
    assert len(keys) == len(set(keys))


def test_the_refined_80_cells_per_diameter_grid_meets_the_whole_bar():
    errors = accuracy.measured_errors(SolverConfig(cells_per_diameter=80, refinement_ends=(5.0, 10.0)))
    assert errors is not None and accuracy.misses(errors) == {}


def test_the_frontier_keeps_the_configurations_nothing_beats_on_cost_and_error():
    bench, _ = _accuracy_cost_module()
    cost = [0.01, 0.1, 0.05, 0.3, 0.2, 1.0]
    error = [10.0, 2.0, 3.0, 2.5, 1.5, 1.5]
    assert bench.pareto_front(cost, error) == [0, 2, 1, 4]


def test_the_warnings_name_the_refined_grid_and_what_an_unmeasured_one_changes(monkeypatch):
    monkeypatch.setattr(accuracy, "_WARNED", set())
    refined = SolverConfig(cells_per_diameter=40, refinement_ends=(5.0, 10.0))
    with pytest.warns(accuracy.AccuracyWarning, match=r"\(40/20/10 cells/D, refined to x = 5, 10 D, lattice velocity "
                                                      r"0\.03\) misses the accuracy bar"):
        accuracy.warn_if_inaccurate(refined)
    centred = SolverConfig(cells_per_diameter=40, refinement_ends=(5.0, 10.0), cylinder_offset=0.0)
    with pytest.warns(accuracy.AccuracyWarning, match=r"has not been measured \(the nearest measured one differs in "
                                                      r"cylinder_offset=0\.0 \(measured: 0\.05\)\)"):
        accuracy.warn_if_inaccurate(centred)
