import os

import pytest
import torch

torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Never touch the user's bank cache from tests."""
    monkeypatch.setenv("AFC_GRAPH_CACHE", str(tmp_path / "cache"))
