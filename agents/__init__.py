"""Policies, PPO and the train / evaluate commands built on afc_graph's public APIs."""

from .policies import Critic, GCNPolicy, MLPPolicy, ReflectionEquivariantGCN, make_policy

__all__ = ["Critic", "GCNPolicy", "MLPPolicy", "ReflectionEquivariantGCN", "make_policy"]
