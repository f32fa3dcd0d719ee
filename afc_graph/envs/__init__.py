"""Adapters: the batched tensor environment and the PettingZoo parallel environment.

Importing this package registers ``afc_graph/Cylinder-v0`` in PettingZoo's parallel registry.
"""

import warnings

from .pettingzoo_env import CylinderParallelEnv, parallel_env
from .tensor_env import CylinderEnv

ENV_ID = "afc_graph/Cylinder-v0"


def _register() -> None:
    import pettingzoo

    if hasattr(pettingzoo, "register") and ENV_ID not in getattr(pettingzoo, "parallel_registry", {}):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pettingzoo.register("parallel", ENV_ID, entry_point="afc_graph.envs.pettingzoo_env:parallel_env")


_register()

__all__ = ["ENV_ID", "CylinderEnv", "CylinderParallelEnv", "parallel_env"]
