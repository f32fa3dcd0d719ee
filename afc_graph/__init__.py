"""afc-graph: the jet-controlled cylinder as a multi-agent RL environment with graph observations."""

__version__ = "0.1.0"
