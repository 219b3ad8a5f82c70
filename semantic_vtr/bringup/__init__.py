"""Bringup: the node graph in one process (the package's launch, for machines with no ``ros2
launch``), bag replay into nodes on a private context, and the graph's observer."""
from semantic_vtr.bringup.graph import build_graph, GraphSpec, node_parameters, run_graph

__all__ = ['GraphSpec', 'node_parameters', 'build_graph', 'run_graph']
