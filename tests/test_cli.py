import json
import subprocess
import sys

import pytest


def run_cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "agents.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_help_lists_commands():
    out = run_cli("--help")
    assert out.returncode == 0 and "validate" in out.stdout and "bank" in out.stdout


@pytest.mark.slow
def test_validate_prints_json_with_the_reference_quantities(tmp_path):
    out = run_cli("validate", "--resolution", "10", "--t-end", "40", "--window", "10", "--no-compile",
                  "--json", str(tmp_path / "v.json"), "--out", str(tmp_path / "out"), "--quiet")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("cells_per_diameter", "mean_cd", "cd_max", "cl_max", "cl_amplitude", "strouhal", "symmetric_cd",
                "jet_flux_error", "wall_s", "cpu_s"):
        assert key in result
    assert json.loads((tmp_path / "v.json").read_text()) == result
    assert (tmp_path / "out" / "forces.png").stat().st_size > 1000
    # 10 cells/D is a coarse grid: drag within 15% and Strouhal within 5% of the references.
    assert result["mean_cd"] == pytest.approx(3.205, rel=0.15)
    assert result["strouhal"] == pytest.approx(0.300, rel=0.05)
    assert result["jet_flux_error"] < 0.10


def test_bad_resolution_is_a_clear_error():
    out = run_cli("validate", "--resolution", "2", "--quiet", "--no-compile")
    assert out.returncode == 2
    assert "cells_per_diameter" in out.stderr and "allowed" in out.stderr


def test_bank_command_builds_the_bank_an_env_of_the_scenario_uses(tmp_path):
    """`bank --resolution 10` used to build a bank at the solver's default lattice velocity, which no scenario uses."""
    from afc_graph import load_scenario
    from afc_graph.scenario import FAST_GRID
    from afc_graph.solver import bank as bank_mod

    out = run_cli("bank", "--scenario", "cylinder11", "--fast-grid", "--resolution", "6", "--cache-dir", str(tmp_path),
                  "--quiet")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    sc = load_scenario("cylinder11", flow={**FAST_GRID, "cells_per_diameter": 6})
    assert result["path"] == str(bank_mod.bank_path(sc.solver_config(), sc.bank.settings(), tmp_path))
    assert result["lattice_velocity"] == sc.flow.lattice_velocity and (tmp_path / result["path"]).exists()
