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


def test_package_xml_declares_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'semantic_vtr'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root if e.tag.endswith('depend')}
    for dep in ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'nav_msgs',
                'visualization_msgs', 'diagnostic_msgs', 'std_srvs', 'rosgraph_msgs'):
        assert dep in deps, dep


def test_constraints_pin_every_requirement():
    pins = {line.split('==')[0].lower().replace('_', '-')
            for line in (REPO / 'constraints.txt').read_text().splitlines()
            if '==' in line and not line.startswith('#')}
    for line in (REPO / 'requirements.txt').read_text().splitlines():
        name = line.split('#')[0].strip().split('[')[0].lower()
        if name:
            assert name in pins, name
