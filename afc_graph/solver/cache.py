"""The cache directory shared by the start-state banks and the native kernel's builds."""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that overrides the cache directory.
CACHE_ENV = "AFC_GRAPH_CACHE"


def default_cache_dir() -> Path:
    """``$AFC_GRAPH_CACHE`` if set, else the user's cache directory for afc-graph."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("afc-graph"))
