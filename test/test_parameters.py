"""One definition per parameter: every node declares exactly its config's parameters, its
``config/<node>.yaml`` has the same defaults, a node started through the bringup, with the YAML
or with nothing gets the same values, and live parameters take effect while read-only ones are
refused with a reason."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
import yaml

from semantic_vtr.bringup.graph import NODE_CONFIGS, node_parameters
from semantic_vtr.core.params import config_from, param_specs, ros_values
from semantic_vtr.errors import ConfigError
from semantic_vtr.core.schemas import MapObject
from semantic_vtr.core.teach_map import Keyframe, TeachMap

REPO = Path(__file__).resolve().parents[1]


def test_every_node_has_a_config_and_a_yaml_with_its_defaults():
    nodes = sorted(p.stem for p in (REPO / 'semantic_vtr' / 'nodes').glob('*.py')
                   if p.stem not in ('__init__', 'common'))
    assert nodes == sorted(NODE_CONFIGS)
    for node, cls in NODE_CONFIGS.items():
        doc = yaml.safe_load((REPO / 'config' / f'{node}.yaml').read_text())
        assert list(doc) == [node] and 'ros__parameters' in doc[node], node
        values = doc[node]['ros__parameters']
        defaults = {s.name: s.default for s in param_specs(cls)}
        assert set(values) == set(defaults), (node, set(values) ^ set(defaults))
        for name, value in values.items():
            assert value == defaults[name] and type(value) is type(defaults[name]), \
                f'config/{node}.yaml {name}: {value!r}, the config says {defaults[name]!r}'
        assert ros_values(cls()) == defaults  # the core's own defaults, in parameter units


def test_config_values_are_checked():
    from semantic_vtr.core.engine import FollowingStageConfig
    cfg = config_from(FollowingStageConfig, {'heading_tolerance_deg': 5.0,
                                             'max_linear_mps': 0.2})
    assert cfg.follower.heading_tolerance_rad == pytest.approx(np.radians(5.0))
    assert cfg.follower.max_linear_mps == 0.2 and cfg.mount.forward_m == 0.10
    for bad, why in (({'max_linear_mps': 2.0}, r'\[0.0, 0.7\]'),
                     ({'direction': 'sideways'}, 'one of'),
                     ({'bump_max': 2.5}, 'integer'), ({'nope': 1}, 'no parameter')):
        with pytest.raises(ValueError, match=why):
            config_from(FollowingStageConfig, bad)


@pytest.fixture
def teach_file(tmp_path):
    objs = tuple(MapObject(i, lbl, 0, (float(i), 0.5 * i, 0.4))
                 for i, lbl in enumerate(['chair', 'tv', 'plant', 'chair']))
    kfs = tuple(Keyframe(k, (0.2 * k, 0.0, 0.0)) for k in range(6))
    return str(TeachMap(objects=objs, keyframes=kfs, metric_scale=1.0).save(
        tmp_path / 'teach.json'))


def _node_class(name):
    import importlib
    module = importlib.import_module(f'semantic_vtr.nodes.{name}')
    return {'slam_frontend': 'SlamFrontendNode', 'semantic_mapper': 'SemanticMapperNode',
            'relocalizer': 'RelocalizerNode', 'path_follower': 'PathFollowerNode',
            'detector': 'DetectorNode'}[name], module


@pytest.mark.parametrize('name', ['slam_frontend', 'semantic_mapper', 'relocalizer',
                                  'path_follower', 'detector'])
def test_a_node_gets_the_same_values_however_it_is_started(ros_context, teach_file, name):
    """The bringup's parameters, ``--params-file config/<node>.yaml`` (as ``ros2 run``), and
    no parameters at all: the node's effective parameters are the same."""
    cls_name, module = _node_class(name)
    cls = getattr(module, cls_name)
    required = {'relocalizer': {'teach_map': teach_file}}.get(name, {})
    req = [Parameter(k, value=v) for k, v in required.items()]
    ways = {
        'bringup': dict(parameter_overrides=node_parameters(name, required)),
        'params file': dict(cli_args=['--ros-args', '--params-file',
                                      str(REPO / 'config' / f'{name}.yaml')],
                            parameter_overrides=req),
        'nothing': dict(parameter_overrides=req)}
    seen = {}
    for way, kwargs in ways.items():
        node = cls(context=ros_context, **kwargs)
        try:
            names = [s.name for s in param_specs(NODE_CONFIGS[name])]
            seen[way] = {n: node.get_parameter(n).value for n in names}
            assert set(names) <= set(node._parameters), way  # noqa: SLF001
        finally:
            node.destroy_node()
    assert seen['bringup'] == seen['params file'] == seen['nothing']


def test_live_parameters_apply_and_fixed_ones_are_refused(ros_context):
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    node = PathFollowerNode(context=ros_context)
    try:
        ok = node.set_parameters([Parameter('max_linear_mps', value=0.1),
                                  Parameter('heading_tolerance_deg', value=4.0)])
        assert all(r.successful for r in ok)
        assert node.stage.config.follower.max_linear_mps == 0.1
        assert node.stage.config.follower.heading_tolerance_rad == pytest.approx(
            np.radians(4.0))
        fixed = node.set_parameters([Parameter('direction', value='backward')])[0]
        assert not fixed.successful and 'read-only' in fixed.reason
        assert node.stage.config.follower.direction == 'forward'
        out = node.set_parameters([Parameter('max_linear_mps', value=5.0)])[0]
        assert not out.successful and node.stage.config.follower.max_linear_mps == 0.1
        # once a route exists, the follower itself drives with the new limit
        T0, T1 = np.eye(4), np.eye(4)
        T0[:3, :3] = T1[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # looking along +x
        T1[0, 3] = 2.0
        node.stage.set_route(np.array([T0, T1]))
        node.set_parameters([Parameter('max_linear_mps', value=0.15)])
        assert node.stage.follower.config.max_linear_mps == 0.15
    finally:
        node.destroy_node()


def test_what_detects_in_process_detects_as_the_detector_node(tmp_path):
    """The offline teach, ``bench repeat`` in process and the benchmarks make their detector
    from the detector node's parameters (config/detector.yaml, or a params file), as the
    graph's detector node does; a command's own flags (``teach --tiles``) go over them."""
    from semantic_vtr.core.engine import DetectionStageConfig, make_detector
    default = make_detector().config
    assert default == DetectionStageConfig().detector_config()
    params = tmp_path / 'detector.yaml'
    params.write_text('detector:\n  ros__parameters:\n    tiles: 3\n    score_threshold: 0.4\n')
    tiled = make_detector(str(params)).config
    assert tiled.tiles == 3 and tiled.score_threshold == 0.4
    assert tiled.class_filter == default.class_filter  # the rest as the node's defaults
    assert make_detector(str(params), tiles=0).config.tiles == 0
    with pytest.raises(ConfigError, match='tiles'):
        make_detector(tiles=99)  # out of the parameter's range
