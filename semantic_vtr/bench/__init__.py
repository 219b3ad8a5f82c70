"""Benchmarks: scripts that print measured figures (``semantic-vtr bench ...``). Never in tests."""
