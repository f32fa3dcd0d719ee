import pytest

from .conftest import benchmark


def _row(side, resolution, cpu, wall, overrides=None):
    return {"side": side, "resolution": resolution, "B": 1, "set": overrides or {},
            "cpu_s_per_env_tstar": cpu, "wall_s_per_env_tstar": wall}


def test_summary_takes_each_sides_median_per_configuration_and_their_ratio():
    rows = [_row("baseline", 40, c, 2 * c) for c in (0.30, 0.50, 0.31)]
    rows += [_row("working_tree", 40, c, 2 * c) for c in (0.20, 0.26, 0.90)]
    rows += [_row("baseline", 40, 1.0, 1.0, {"refinement_ends": [5.0]}),
             _row("working_tree", 40, 0.5, 0.5, {"refinement_ends": [5.0]})]
    uniform, refined = benchmark("throughput_against").summary(rows)["configurations"]
    assert uniform["set"] == {} and refined["set"] == {"refinement_ends": [5.0]}
    assert uniform["baseline"] == {"runs": 3, "cpu_s_per_env_tstar": 0.31, "wall_s_per_env_tstar": 0.62}
    assert uniform["working_tree"]["cpu_s_per_env_tstar"] == 0.26
    assert uniform["cpu_ratio"] == pytest.approx(0.26 / 0.31, abs=1e-4)
    assert refined["cpu_ratio"] == 0.5


def test_rounds_below_one_are_refused():
    with pytest.raises(SystemExit):
        benchmark("throughput_against").main(["--baseline", "HEAD", "--rounds", "0"])
