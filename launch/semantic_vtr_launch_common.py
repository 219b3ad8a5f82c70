"""What teach.launch.py and repeat.launch.py share: each node's installed config/<node>.yaml,
then the launch argument params_file over it (when given), use_sim_time for the nodes that read
their clock, and the camera-side nodes (SLAM, detector, mapper), as semantic_vtr/bringup/graph.py
builds them."""
import os
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from semantic_vtr.bringup.graph import CLOCK_NODES


def config(node: str, overrides: dict[str, Any] | None = None) -> list[Any]:
    """config/<node>.yaml, params_file (or the same YAML again when it is not given), then
    use_sim_time where the node reads its clock (``CLOCK_NODES``: the others act on their
    messages' stamps and are kept off /clock, as in the bringup), and ``overrides``."""
    yaml = os.path.join(get_package_share_directory('semantic_vtr'), 'config', f'{node}.yaml')
    chosen = PythonExpression(["'", LaunchConfiguration('params_file'), "' or '", yaml, "'"])
    params: list[Any] = [yaml, chosen]
    if node in CLOCK_NODES:
        params.append({'use_sim_time': LaunchConfiguration('use_sim_time')})
    if overrides:
        params.append(overrides)
    return params


def camera_nodes(mode: str, map_path: Any) -> list[Node]:
    """slam_frontend, detector and semantic_mapper (in ``mode``, writing/reading ``map_path``)."""
    return [Node(package='semantic_vtr', executable=name, name=name, output='screen',
                 parameters=config(name, extra))
            for name, extra in (('slam_frontend', None), ('detector', None),
                                ('semantic_mapper', {'mode': mode, 'map_path': map_path}))]
