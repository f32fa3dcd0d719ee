from pathlib import Path

import pytest

from afc_graph import ScenarioError, available_scenarios, load_scenario
from afc_graph.scenario import FAST_GRID

REQUIRED = {"cylinder11", "rabault151", "wake9", "ring", "cylinder11_centred", "symmetric", "random11"}


def test_required_scenarios_ship():
    assert REQUIRED <= set(available_scenarios())


@pytest.mark.parametrize("name", available_scenarios())
def test_every_scenario_loads(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.probe_graph().is_connected()
    sc.solver_config()


def test_overrides_by_field_and_by_section():
    sc = load_scenario("cylinder11", t_end=2.0, flow={**FAST_GRID, "cells_per_diameter": 12})
    assert sc.episode.t_end == 2.0 and sc.flow.cells_per_diameter == 12
    with pytest.raises(ScenarioError, match="override 'nonsense' is unknown"):
        load_scenario("cylinder11", nonsense=1)
    with pytest.raises(ScenarioError, match="not found; shipped scenarios"):
        load_scenario("no_such_scenario")


BASE = """
name = "t"
[[probes.groups]]
kind = "grid"
x = [0.75, 1.5, 3.5]
y = [-1.0, 0.0, 1.0]
"""

# (TOML added to BASE or replacing it, the field the error must name)
MISTAKES = [
    ("[flow]\ncells_per_diameter = 2.5\n", "flow].cells_per_diameter"),
    ("[flow]\ncells_per_diameter = 2\n", "cells_per_diameter"),
    ("[flow]\nreynods = 100\n", "unknown field(s) ['reynods']"),
    ("[flow]\nsymmetric = \"no\"\n", "flow].symmetric"),
    ("[flow]\ncylinder_offset = 3.0\n", "cylinder_offset"),
    ("[jets]\nmax_strength = 2.0\n", "jets.max_strength"),
    ("[jets]\ntime_constant = -1.0\n", "jet_time_constant"),
    ("[episode]\ncontrol_interval = 0.0\n", "episode.control_interval"),
    ("[episode]\nt_end = 0.1\n", "episode.t_end"),
    ("[episode]\nstart_phases = [0, 9]\n", "episode.start_phases"),
    ("[reward]\nkind = \"lift\"\n", "reward.kind"),
    ("[reward]\ncd_uncontrolled = 2.0\ncd_min = 2.5\n", "reward.cd_min"),
    ("[reward]\ncd_min = \"bnak\"\n", "reward.cd_min"),
    ("[reward]\nlift_ema_time = -1.0\n", "reward.lift_ema_time"),
    ("[observation]\nfeatures = [\"pressure\", \"velocity\"]\n", "observation.features"),
    ("[observation]\npressure_reference = \"inlet\"\n", "observation.pressure_reference"),
    ("[graph]\nconnectivity = \"full\"\n", "graph.connectivity"),
    ("[graph]\nconnectivity = \"radius\"\nradius = 0.1\n", "graph"),
    ("[graph]\nconnectivity = \"edges\"\nedges = [[0, 1], [2, 3]]\n", "disconnected"),
    ("[graph]\nconnectivity = \"edges\"\nedges = [[0, 42]]\n", "edges: refers to probe 42"),
    ("[[probes.groups]]\nkind = \"points\"\ncoords = [[0.1, 0.1]]\n", "outside the cylinder"),
    ("[[probes.groups]]\nkind = \"points\"\ncoords = [[1.0, 3.0]]\n", "inside the channel"),
    ("[[probes.groups]]\nkind = \"points\"\ncoords = [[0.75, 1.0]]\n", "distinct positions"),
    ("[[probes.groups]]\nkind = \"spiral\"\n", "probes.groups[1].kind"),
    ("[[probes.groups]]\nkind = \"ring\"\nradius = 1.0\n", "missing ['count']"),
    ("[[probes.groups]]\nkind = \"ring\"\nradius = 1.0\ncount = \"six\"\n", "probes.groups[1].count"),
    ("colour = \"red\"\n", "unknown top-level key(s) ['colour']"),
    ("[flow]\nsymmetric = true\n", "jets.max_strength"),
    ("[flow\n", "not valid TOML"),
]


@pytest.mark.parametrize("extra, field", MISTAKES)
def test_bad_scenarios_get_a_clear_error_naming_the_field(tmp_path, extra, field):
    path = tmp_path / "bad.toml"
    text = BASE.replace('name = "t"\n', 'name = "t"\n' + extra) if extra.startswith(("colour",)) else BASE + extra
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert field in message, message
    assert str(path) in message
    assert "allowed" in message or "not valid TOML" in message or "not found" in message


def test_relative_path_resolution_and_resolved_config_round_trip(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(BASE)
    sc = load_scenario(str(path))
    assert Path(sc.source) == path
    assert sc.to_dict()["probes"]["groups"][0]["kind"] == "grid"


def test_jet_strengths_that_diverge_on_the_grid_are_refused_at_load():
    """0.3-0.5 Q_ref passed validation and diverged within 1-3 actions at 10 cells/D."""
    from afc_graph.scenario import MAX_STABLE_JET_STRENGTH

    limit = MAX_STABLE_JET_STRENGTH[(10, 0.05)]
    assert load_scenario("cylinder11", jets={"max_strength": limit}, flow=FAST_GRID).jets.max_strength == limit
    with pytest.raises(ScenarioError, match=r"jets.max_strength: got 0.3; allowed: .*\[0, 0.25\], the largest that "
                                            r"ran stably on this grid"):
        load_scenario("cylinder11", jets={"max_strength": 0.3}, flow=FAST_GRID)
    with pytest.raises(ScenarioError, match=r"\[0, 0.15\]"):  # the shipped grid: 40 cells/D at the jets
        load_scenario("cylinder11", jets={"max_strength": 0.2})
    with pytest.raises(ScenarioError, match="on any measured grid"):
        load_scenario("cylinder11", jets={"max_strength": 0.3}, flow={**FAST_GRID, "cells_per_diameter": 12})


def test_start_phases_follow_the_bank_phase_count():
    sc = load_scenario("cylinder11", bank={"n_phases": 12}, episode={"start_phases": [0, 11]})
    assert sc.bank.settings().n_phases == 12
    with pytest.raises(ScenarioError, match=r"episode.start_phases: got \[0, 8\]; allowed: .*0..7"):
        load_scenario("cylinder11", episode={"start_phases": [0, 8]})
    with pytest.raises(ScenarioError, match=r"bank.n_phases: got 0; allowed: an integer in \[1, 64\]"):
        load_scenario("cylinder11", bank={"n_phases": 0})


# Scenario fields that made loading hang, allocate without bound, or pass values through unchecked.
UNBOUNDED = [
    ("[[probes.groups]]\nkind = \"random\"\ncount = 2000\nseed = 0\n", r"probes.groups\[1\].count: got 2000"),
    ("[[probes.groups]]\nkind = \"random\"\ncount = 900\nseed = 0\n",
     r"probes.groups\[1\]: got '900 probes 0.15 apart"),
    ("[[probes.groups]]\nkind = \"ring\"\nradius = 1.0\ncount = -1\n", r"probes.groups\[1\].count: got -1"),
    ("[[probes.groups]]\nkind = \"grid\"\nx = [" + ", ".join(["2.0"] * 400) + "]\ny = ["
     + ", ".join(["0.1"] * 300) + "]\n", r"probes.groups\[1\]: got '400 x 300 probes'"),
    ("[episode]\ncontrol_interval = 1e9\n", "episode.t_end"),
    ("[episode]\ncontrol_interval = 1e307\nt_end = 1e307\n", r"episode.t_end: got 1e\+307"),
    ("[observation]\npressure_scale = 1e-40\n", "observation.pressure_scale"),
    ("[jets]\ntime_constant = 1e300\n", "jets.time_constant"),
    ("[[probes.groups]]\nkind = \"points\"\ncoords = [[1.0, 0.2, 0.3]]\n", r"probes.groups\[1\].coords\[0\]"),
    ("[graph]\nconnectivity = \"edges\"\nedges = [[0, 1.5]]\n", r"edges\[0\]: got \(0, 1.5\); allowed"),
]


@pytest.mark.parametrize("extra, field", UNBOUNDED)
def test_scenario_fields_are_bounded_and_checked(tmp_path, extra, field):
    path = tmp_path / "bad.toml"
    path.write_text(BASE + extra)
    with pytest.raises(ScenarioError, match=field):
        load_scenario(path)


def test_huge_strings_and_other_encodings_are_refused_without_echoing_them(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text(BASE.replace('name = "t"', 'name = "t"\ndescription = "' + "x" * 100_000 + '"'))
    with pytest.raises(ScenarioError, match=r"description: got 'xxx.*\(100002 characters\); allowed") as info:
        load_scenario(path)
    assert len(str(info.value)) < 400
    path.write_text("x = \"" + "y" * 300_000 + "\"\n")
    with pytest.raises(ScenarioError, match="at most 262144 bytes"):
        load_scenario(path)
    path.write_bytes(BASE.encode("utf-16"))
    with pytest.raises(ScenarioError, match=r"big.toml: not UTF-8 text"):
        load_scenario(path)


def test_the_flow_table_is_the_solver_configuration_with_its_defaults():
    """[flow] re-declared five SolverConfig fields with other defaults (10 cells/D, U = 0.05 against 40, 0.03)."""
    from afc_graph.scenario import scenario_from_dict
    from afc_graph.solver import SolverConfig

    bare = scenario_from_dict({"probes": {"groups": [{"kind": "points", "coords": [[1.0, 0.0], [2.0, 0.5]]}]},
                               "graph": {"connectivity": "edges", "edges": [[0, 1]]}})
    assert bare.solver_config() == SolverConfig()
    sc = load_scenario("cylinder11", flow={"bulk_viscosity_ratio": 1.0, "cylinder_interpolation": "quadratic"})
    assert sc.solver_config().bulk_viscosity_ratio == 1.0 and sc.solver_config().refinement_ends == (5.0, 8.0)
    assert scenario_from_dict(sc.to_dict()).solver_config() == sc.solver_config()
    with pytest.raises(ScenarioError, match=r"\['jet_width_deg'\] belong in \[jets\]; allowed there"):
        load_scenario("cylinder11", flow={"jet_width_deg": 12.0})


def test_a_policy_moved_to_another_layout_keeps_its_grid_and_equilibrium():
    """Layout transfer and reflection load the target scenario on the trained policy's grid (``grid_of``): a
    policy trained on the full-height strips with the standard equilibrium (the study's runs) meets them there
    too, not the box, the incompressible equilibrium and the bulk viscosity the scenarios ship now."""
    from afc_graph.scenario import grid_of

    shipped = load_scenario("wake9").flow
    assert shipped.equilibrium == "incompressible" and shipped.box and shipped.bulk_viscosity_ratio == 20.0
    strips = {"equilibrium": "compressible", "refinement_ends": [5.0, 10.0], "refinement_box": [],
              "bulk_viscosity_ratio": 10.0}
    trained = load_scenario("cylinder11", flow=strips)
    target = load_scenario("wake9", flow=grid_of(trained.flow))
    assert target.flow.equilibrium == "compressible" and not target.flow.box
    assert target.flow.refinement_ends == trained.flow.refinement_ends == (5.0, 10.0)
    assert target.flow.bulk_viscosity_ratio == 10.0

