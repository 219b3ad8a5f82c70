"""The package installs as an ament_python package: entry points, resource marker, config."""
from __future__ import annotations

from pathlib import Path
import re
import xml.etree.ElementTree as ET


REPO = Path(__file__).resolve().parents[1]


def test_every_node_module_has_a_console_script():
    setup = (REPO / 'setup.py').read_text()
    node_files = sorted(p.stem for p in (REPO / 'semantic_vtr' / 'nodes').glob('*.py')
                        if p.stem not in ('__init__', 'common'))
    for name in node_files:
        assert re.search(rf"'{name}': 'semantic_vtr\.nodes\.{name}:main'", setup), name
        module = (REPO / 'semantic_vtr' / 'nodes' / f'{name}.py').read_text()
        assert 'def main(args' in module, name
    assert 'semantic-vtr = semantic_vtr.cli.main:main' in setup


def test_ament_resource_marker_and_data_files():
    assert (REPO / 'resource' / 'semantic_vtr').is_file()
    setup = (REPO / 'setup.py').read_text()
    assert "share/ament_index/resource_index/packages" in setup
    assert "'package.xml'" in setup and 'config/' in setup


ROS_PACKAGE = re.compile(r'^(?:from|import)\s+([a-z0-9_]+?_(?:msgs|srvs|interfaces)|rclpy|'
                         r'ament_index_python|launch|launch_ros)\b', re.M)


def test_package_xml_declares_every_imported_ros_package():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'semantic_vtr'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root if e.tag.endswith('depend')}
    imported = set()
    for path in [*(REPO / 'semantic_vtr').rglob('*.py'), *(REPO / 'launch').glob('*.py')]:
        imported |= set(ROS_PACKAGE.findall(path.read_text()))
    assert {'rclpy', 'tf2_msgs', 'vision_msgs', 'rcl_interfaces'} <= imported
    missing = {p for p in imported if p not in deps}
    assert not missing, f'imported but not in package.xml: {sorted(missing)}'
    # rosdep keys that do not exist (rosdistro rosdep/python.yaml) stay out
    assert not deps & {'python3-mcap-pip', 'python3-threadpoolctl'}


def _requirements(path: Path) -> list[str]:
    """The package names of a requirements file, its ``-r`` includes followed."""
    names = []
    for line in path.read_text().splitlines():
        line = line.split('#')[0].strip()
        if line.startswith('-r '):
            names += _requirements(path.parent / line[3:].strip())
        elif line:
            names.append(line.split('[')[0].lower())
    return names


def test_constraints_pin_every_requirement():
    pins = {line.split('==')[0].lower().replace('_', '-')
            for line in (REPO / 'constraints.txt').read_text().splitlines()
            if '==' in line and not line.startswith('#')}
    everything = _requirements(REPO / 'requirements.txt')
    for name in everything:
        assert name.replace('_', '-') in pins, name
    for part in (REPO / 'requirements').glob('*.txt'):  # every part is in the no-ROS set-up
        assert set(_requirements(part)) <= set(everything), part.name


def test_a_ros_install_gets_no_pip_ros_or_apt_python():
    """requirements/runtime.txt (for a ROS install) shadows neither apt's ROS nor its numpy."""
    runtime = _requirements(REPO / 'requirements' / 'runtime.txt')
    assert runtime and not [n for n in runtime if n.startswith('ros-') or n in (
        'numpy', 'scipy', 'opencv-python-headless', 'pyyaml', 'matplotlib')]
