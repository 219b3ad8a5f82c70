"""The ros2launch files (launch/*.launch.py) build the graph the bringup builds: the same nodes,
each with its installed config/<node>.yaml, parameter overrides the node declares, and
use_sim_time only for the nodes that read their clock (bringup.graph.CLOCK_NODES).

``launch`` and ``launch_ros`` are not on PyPI: they are replaced here by recorders of what the
launch files ask of them (a real Jazzy install runs the same files under ``ros2 launch``)."""
from __future__ import annotations

import importlib.util
from pathlib import Path
import re
import sys
import types
from typing import Any

import pytest

from semantic_vtr.bringup.graph import CLOCK_NODES, NODE_CONFIGS
from semantic_vtr.core.params import param_specs

REPO = Path(__file__).resolve().parents[1]
SHARE = '/opt/ros/jazzy/share/semantic_vtr'


class _Recorded:
    """Any launch action or substitution: what it was built with."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(_Recorded):
    pass


class DeclareLaunchArgument(_Recorded):
    pass


class Node(_Recorded):
    pass


def _stub_modules(monkeypatch: pytest.MonkeyPatch) -> None:
    modules = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {'DeclareLaunchArgument': DeclareLaunchArgument},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration,
                                 'PythonExpression': _Recorded},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Node},
        'ament_index_python': {}, 'ament_index_python.packages': {
            'get_package_share_directory': lambda package: f'/opt/ros/jazzy/share/{package}'},
    }
    for name, attrs in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.delitem(sys.modules, 'semantic_vtr_launch_common', raising=False)


def _launch(monkeypatch: pytest.MonkeyPatch, name: str) -> tuple[list[Node], set[str]]:
    """The nodes and the declared argument names of launch/<name>.launch.py."""
    _stub_modules(monkeypatch)
    spec = importlib.util.spec_from_file_location(name, REPO / 'launch' / f'{name}.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    actions = module.generate_launch_description().args[0]
    return ([a for a in actions if isinstance(a, Node)],
            {a.args[0] for a in actions if isinstance(a, DeclareLaunchArgument)})


def _arguments_used(value: Any) -> set[str]:
    """The launch arguments a parameter value refers to."""
    if isinstance(value, LaunchConfiguration):
        return {value.args[0]}
    if isinstance(value, _Recorded):
        return set().union(*map(_arguments_used, value.args[0]))
    return set()


def _check_nodes(nodes: list[Node], declared: set[str]) -> set[str]:
    scripts = set(re.findall(r"'(\w+)': 'semantic_vtr\.nodes\.\w+:main'",
                             (REPO / 'setup.py').read_text()))
    used = set()
    for node in nodes:
        name = node.kwargs['name']
        assert node.kwargs['package'] == 'semantic_vtr' and node.kwargs['executable'] == name
        assert name in scripts, f'{name}: no console script'
        yaml, chosen, *rest = node.kwargs['parameters']
        assert yaml == f'{SHARE}/config/{name}.yaml'
        assert (REPO / 'config' / f'{name}.yaml').is_file()
        assert _arguments_used(chosen) == {'params_file'}
        sim_time = [d for d in rest if 'use_sim_time' in d]
        assert bool(sim_time) == (name in CLOCK_NODES), name
        declares = {s.name for s in param_specs(NODE_CONFIGS[name])}
        for overrides in rest:
            assert set(overrides) - {'use_sim_time'} <= declares, (name, overrides)
            for value in overrides.values():
                used |= _arguments_used(value)
        for _, to in node.kwargs.get('remappings', []):
            used |= _arguments_used(to)
    assert used <= declared, f'undeclared launch arguments {sorted(used - declared)}'
    return used


def test_repeat_launch_is_the_bringups_repeat_graph(monkeypatch):
    nodes, declared = _launch(monkeypatch, 'repeat')
    names = [n.kwargs['name'] for n in nodes]
    assert names == ['slam_frontend', 'detector', 'semantic_mapper', 'relocalizer',
                     'path_follower']
    used = _check_nodes(nodes, declared)
    # every declared argument acts on some node (params_file through the YAML it picks)
    assert declared == used | {'params_file'}
    mapper = nodes[2].kwargs['parameters'][-1]
    assert mapper['mode'] == 'repeat' and _arguments_used(mapper['map_path']) == {'teach_map'}
    follower = nodes[4].kwargs
    assert [(a, _arguments_used(b)) for a, b in follower['remappings']] == [
        ('cmd_vel', {'cmd_vel'})]


def test_teach_launch_is_the_bringups_teach_graph_and_off_the_clock(monkeypatch):
    nodes, declared = _launch(monkeypatch, 'teach')
    assert [n.kwargs['name'] for n in nodes] == ['slam_frontend', 'detector', 'semantic_mapper']
    used = _check_nodes(nodes, declared)
    assert declared == used | {'params_file'} == {'map_path', 'params_file'}
    assert nodes[2].kwargs['parameters'][-1]['mode'] == 'teach'
