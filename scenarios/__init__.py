"""The shipped scenario files (TOML), packaged as ``afc_graph.scenarios``."""
