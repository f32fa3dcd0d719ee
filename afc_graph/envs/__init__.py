"""Adapters: the batched tensor environment, the PettingZoo parallel and AEC environments and the
single-agent Gymnasium environment (registered as ``afc_graph/CylinderSingle-v0`` on ``import afc_graph``).

Importing this package registers ``afc_graph/Cylinder-v0`` in PettingZoo's parallel and AEC registries.
"""

import warnings

from .gymnasium_env import CylinderGymEnv
from .pettingzoo_env import CylinderParallelEnv, env, parallel_env, raw_env
from .tensor_env import CylinderEnv

ENV_ID = "afc_graph/Cylinder-v0"


def _register() -> None:
    import pettingzoo

    if not hasattr(pettingzoo, "register"):  # PettingZoo before its registry
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for kind, entry in (("parallel", "parallel_env"), ("aec", "env")):
            if ENV_ID not in getattr(pettingzoo, f"{kind}_registry", {}):
                pettingzoo.register(kind, ENV_ID, entry_point=f"afc_graph.envs.pettingzoo_env:{entry}")


_register()

__all__ = ["ENV_ID", "CylinderEnv", "CylinderGymEnv", "CylinderParallelEnv", "env", "parallel_env", "raw_env"]
