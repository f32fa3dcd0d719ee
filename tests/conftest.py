import importlib
import importlib.util
import os
from pathlib import Path

import pytest
import torch

from afc_graph.scenario import FAST_GRID

torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))

#: Shorter bank generation for tests (10 cells/D sheds by t* = 20; see docs/validation.md).
TEST_BANK = {"warmup": 30.0, "stats_window": 10.0, "symmetric_time": 20.0}
#: The env and training tests run on the fast grid (the scenarios' accurate grid costs 25 times more).
FAST = FAST_GRID


#: The benchmark scripts, which the tests import by path (they are scripts, not a package).
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark(name: str):
    """The module of ``benchmarks/<name>.py``."""
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def perturbed(flow, batch: int, seed: int = 0, strength: float = 0.01):
    """``batch`` copies of ``flow``'s start state with 0.1% seeded noise on every population and the jets at
    ``strength``: a state on which every part of the step (and of a refined grid's coupling) shows."""
    from afc_graph.solver import FlowState

    state = flow.initial_state(batch)
    g = torch.Generator().manual_seed(seed)
    noise = 1 + 1e-3 * torch.randn(state.populations.shape, generator=g, dtype=torch.float64)
    return FlowState(state.populations * noise.to(flow.dtype), state.jet_strength + strength, state.step)
#: Integrations whose pins clash with the ``[test]`` extra; CI runs their tests in a venv of their own.
OWN_VENV = {"benchmarl"}


def integration(module: str):
    """Import an optional integration's ``module``, or skip the test where it is not installed.

    Under CI (``CI=true``) a missing integration fails instead: CI never skips one. The libraries in
    :data:`OWN_VENV` are the exception in the main venv; where ``AFC_GRAPH_REQUIRE`` names one (their own
    venv's step in ``.ci/run``), it is required even outside CI.
    """
    top = module.split(".")[0]
    required = top in os.environ.get("AFC_GRAPH_REQUIRE", "").split(",") or (
        os.environ.get("CI", "").lower() == "true" and top not in OWN_VENV)
    try:
        return importlib.import_module(module)
    except ImportError as err:
        if required:
            pytest.fail(f"the integration {module!r} is required here but cannot be imported: {err}")
        pytest.skip(f"{module} is not installed" + (" (CI tests it in its own venv)" if top in OWN_VENV else ""),
                    allow_module_level=True)


@pytest.fixture(scope="session")
def bank_cache(tmp_path_factory):
    """One bank cache for the whole session: each solver configuration is generated once."""
    return tmp_path_factory.mktemp("bank-cache")


@pytest.fixture(autouse=True)
def _isolated_cache(bank_cache, monkeypatch):
    """Never touch the user's bank cache from tests."""
    monkeypatch.setenv("AFC_GRAPH_CACHE", str(bank_cache))
