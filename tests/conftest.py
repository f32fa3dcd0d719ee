import os

import pytest
import torch

from afc_graph.scenario import FAST_GRID

torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))

#: Shorter bank generation for tests (10 cells/D sheds by t* = 20; see docs/validation.md).
TEST_BANK = {"warmup": 30.0, "stats_window": 10.0, "symmetric_time": 20.0}
#: The env and training tests run on the fast grid (the scenarios' accurate grid costs 25 times more).
FAST = FAST_GRID


@pytest.fixture(scope="session")
def bank_cache(tmp_path_factory):
    """One bank cache for the whole session: each solver configuration is generated once."""
    return tmp_path_factory.mktemp("bank-cache")


@pytest.fixture(autouse=True)
def _isolated_cache(bank_cache, monkeypatch):
    """Never touch the user's bank cache from tests."""
    monkeypatch.setenv("AFC_GRAPH_CACHE", str(bank_cache))
