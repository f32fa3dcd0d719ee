import pytest

from afc_graph.solver import ConfigError, SolverConfig


@pytest.mark.parametrize("field, value", [
    ("cells_per_diameter", 2), ("cells_per_diameter", 20.5), ("reynolds", -1.0), ("lattice_velocity", 0.5),
    ("height", 1.0), ("cylinder_offset", 2.0), ("symmetric", "yes"), ("jet_width_deg", 0.0),
    ("jet_time_constant", -1.0), ("sponge_length", -2.0), ("trt_magic", 0.0), ("perturbation", 3.0),
])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ConfigError, match=f"SolverConfig.{field}: got"):
        SolverConfig(**{field: value})


def test_unknown_field_is_rejected_with_the_allowed_ones():
    with pytest.raises(ConfigError, match="unknown field.*resolution"):
        SolverConfig.from_dict({"resolution": 20})


def test_time_step_and_viscosity_follow_the_resolution():
    for n in (8, 10, 16, 20, 30, 40):
        cfg = SolverConfig(cells_per_diameter=n)
        assert cfg.viscosity_lattice == pytest.approx(cfg.lattice_velocity * n / cfg.reynolds)
        assert cfg.dt == pytest.approx(cfg.lattice_velocity / n)
    with pytest.raises(ConfigError, match="tau > 0.5005"):
        SolverConfig(cells_per_diameter=4, lattice_velocity=0.002)


def test_round_trip_through_dict():
    cfg = SolverConfig(cells_per_diameter=12, cylinder_offset=0.0)
    assert SolverConfig.from_dict(cfg.to_dict()) == cfg
