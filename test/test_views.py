"""The RViz config and the Foxglove layout in config/: they parse, their fixed frame is map, and
every topic they show is one the graph publishes (and the recorder records, images apart)."""
from __future__ import annotations

import json
from pathlib import Path
import re

import yaml

from semantic_vtr.io.recording import DEFAULT_TOPICS

CONFIG = Path(__file__).resolve().parents[1] / 'config'
SHOWN_ONLY_LIVE = {'/detections/image'}  # an image stream: not in the recorder's defaults


def test_rviz_config_shows_graph_topics_in_map():
    doc = yaml.safe_load((CONFIG / 'semantic_vtr.rviz').read_text())
    manager = doc['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'map'
    topics = {d['Topic']['Value'] for d in manager['Displays'] if 'Topic' in d}
    assert {'/vtr/route', '/vtr/base_pose', '/vtr/map_markers'} <= topics
    assert topics <= set(DEFAULT_TOPICS) | SHOWN_ONLY_LIVE, topics
    latched = {d['Topic']['Value'] for d in manager['Displays']
               if d.get('Topic', {}).get('Durability Policy') == 'Transient Local'}
    assert {'/vtr/route', '/vtr/map_markers'} <= latched  # published latched


def test_foxglove_layout_shows_graph_topics_in_map():
    doc = json.loads((CONFIG / 'foxglove_layout.json').read_text())
    three_d = doc['configById']['3D!vtr']
    assert three_d['followTf'] == 'map'
    text = json.dumps(doc)
    topics = set(re.findall(r'"(/[a-z_/]+)', text))
    assert topics <= set(DEFAULT_TOPICS) | SHOWN_ONLY_LIVE, topics
    panels = set(re.findall(r'"([A-Za-z0-9]+![a-z]+)"', json.dumps(doc['layout'])))
    assert panels <= set(doc['configById'])
