"""The package's layers import only downward: core < io / sim < nodes < bringup / pipeline <
bench < cli. ``semantic_vtr.testing`` is the tests' harness: nothing in the package imports it.
Imports inside functions count too (they are how upward imports used to hide)."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'semantic_vtr'

# the layer of each top-level module or sub-package of semantic_vtr
LAYERS = {
    'errors': 0, 'share': 0, 'core': 0,
    'io': 1, 'sim': 1, 'conversions': 1, 'standard_msgs': 1, 'plotting': 1,
    'nodes': 2,
    'bringup': 3, 'pipeline': 3,
    'bench': 4, 'testing': 4,
    'cli': 5,
    '__init__': 0,  # the package itself: its version, no imports
}


def _unit(module: str) -> str:
    """``semantic_vtr.core.follower`` -> ``core``."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else '__init__'


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported semantic_vtr module) of every import in ``path``, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
            mods = [n for n in names if n.startswith('semantic_vtr')]
            if mods:
                # 'from semantic_vtr import conversions': the unit is the imported name
                out.append((node.lineno, mods[-1] if node.module == 'semantic_vtr'
                            else node.module))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names
                    if a.name.startswith('semantic_vtr')]
    return out


def test_every_unit_has_a_layer():
    units = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == '.py' or (p.is_dir() and (p / '__init__.py').is_file()))}
    assert units <= set(LAYERS), sorted(units - set(LAYERS))


def test_imports_go_downward_only():
    wrong = []
    for path in sorted(PACKAGE.rglob('*.py')):
        rel = path.relative_to(PACKAGE.parent).with_suffix('')
        unit = _unit('.'.join(rel.parts))
        for line, module in _imports(path):
            target = _unit(module)
            if target == 'testing' and unit != 'testing':
                wrong.append(f'{rel}:{line} imports the test harness {module}')
            elif LAYERS[target] > LAYERS[unit]:
                wrong.append(f'{rel}:{line} ({unit}) imports {module} ({target}), a layer up')
    assert not wrong, '\n'.join(wrong)


def test_core_and_sim_never_import_ros():
    for path in list((PACKAGE / 'core').rglob('*.py')) + list((PACKAGE / 'sim').rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                top = name.split('.')[0]
                assert top != 'rclpy' and not top.endswith('_msgs') and \
                    not top.endswith('_srvs'), f'{path} imports {name}'


def test_the_nodes_off_sim_time_read_no_clock():
    """The bringup puts only CLOCK_NODES on /clock with the simulator: every other node of
    the graph must act on its messages' stamps alone (no clock read, no timer), or it would
    mix the system clock into a simulated run."""
    from semantic_vtr.bringup.graph import CLOCK_NODES, REPEAT_ORDER
    reads = ('get_clock', 'create_timer', 'create_rate')
    wrong = []
    for name in set(REPEAT_ORDER) - CLOCK_NODES:
        path = PACKAGE / 'nodes' / f'{name}.py'
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Attribute) and node.attr in reads:
                wrong.append(f'{path.name}:{node.lineno} {node.attr}')
    assert not wrong, wrong
