"""Whole-system pipelines without DDS (the same cores as the nodes), for the simulator."""
