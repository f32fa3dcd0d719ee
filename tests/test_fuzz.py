"""Property-based fuzzing (Hypothesis) of scenario files, env actions and command-line overrides.

Each example either fails with a clear error that names the field and what is allowed, or gives a
finite, valid result; never a hang, a raw traceback or a silently changed value. The example counts
are fixed, so the suite's time is bounded.
"""

import math
import string

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import afc_graph
from afc_graph.cli import parse_override
from afc_graph.scenario import SECTIONS, ScenarioError, load_scenario, scenario_from_dict
from afc_graph.solver import ConfigError, SolverConfig

from .conftest import FAST, TEST_BANK

BASE = load_scenario("cylinder11").to_dict()
FIELDS = [(sec, f) for sec, cls in SECTIONS.items() for f in cls.__dataclass_fields__]
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3), st.text(string.printable, max_size=40), st.text(max_size=3000),
    st.lists(st.floats(-5, 5), max_size=5), st.lists(st.lists(st.floats(-5, 5), max_size=4), max_size=30),
    st.lists(st.integers(-3, 3), max_size=6))
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


def _as_toml_value(v):
    return [_as_toml_value(x) for x in v] if isinstance(v, (list, tuple)) else v


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(FIELDS), VALUES), min_size=1, max_size=3))
def test_any_scenario_field_gives_a_named_error_or_a_valid_scenario(changes):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for (sec, name), value in changes:
        if value is None:
            data[sec].pop(name, None)
        else:
            data[sec][name] = _as_toml_value(value)
    try:
        sc = scenario_from_dict(data, source="fuzz.toml")
    except ScenarioError as exc:
        text = str(exc)
        assert text.startswith("fuzz.toml: ") and ("allowed" in text or "must be" in text), text
        assert len(text) < 2000  # a huge value is cut, not echoed
        return
    config = sc.solver_config()
    positions = sc.layout().flow_aligned()
    assert np.isfinite(positions).all() and len(positions) <= 1000
    assert math.isfinite(config.dt) and sc.episode.t_end <= 1e4
    assert sc.probe_graph().is_connected()


@FUZZ
@given(st.dictionaries(st.sampled_from(sorted(SolverConfig.__dataclass_fields__) + ["bogus"]), VALUES, max_size=3))
def test_any_solver_override_gives_a_named_error_or_a_valid_config(overrides):
    try:
        config = SolverConfig(**{"cells_per_diameter": 8, **overrides})
    except ConfigError as exc:
        assert "SolverConfig." in str(exc) and "allowed" in str(exc)
        return
    except TypeError as exc:  # a keyword that is no field
        assert "bogus" in str(exc)
        return
    assert 0.5 < 3 * config.viscosity_lattice + 0.5 and math.isfinite(config.dt)


@FUZZ
@given(st.text(max_size=60))
def test_command_line_overrides_parse_or_are_refused(text):
    import argparse

    try:
        field, value = parse_override(text)
    except argparse.ArgumentTypeError as exc:
        assert "FIELD=VALUE" in str(exc)
        return
    assert field and text.startswith(field + "=")


@pytest.fixture(scope="module")
def env():
    return afc_graph.make_env("cylinder11", num_envs=2, t_end=1.0, bank=TEST_BANK, flow=FAST)


ACTIONS = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=0, max_size=25),
    st.lists(st.lists(st.floats(-1e6, 1e6, width=32), min_size=1, max_size=12), min_size=1, max_size=3))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(ACTIONS)
def test_any_action_gives_a_named_error_or_a_bounded_command(env, actions):
    try:
        a = torch.tensor(actions, dtype=torch.float32)
    except (ValueError, TypeError):  # ragged lists are no tensor at all
        return
    try:
        command = env.jet_command(a)
    except ValueError as exc:
        assert "allowed" in str(exc) or "non-finite" in str(exc)
        return
    assert command.shape == (2,) and bool(torch.isfinite(command).all())
    assert float(command.abs().max()) <= env.max_strength * (1 + 1e-6)
