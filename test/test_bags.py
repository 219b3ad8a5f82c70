"""The committed bags replay and match bags/README.md."""
from __future__ import annotations

from pathlib import Path
import re

import pytest

from semantic_vtr.io.bag import BagReader, read_info
from semantic_vtr.testing import replay_bag

BAGS = Path(__file__).resolve().parents[1] / 'bags'


def readme_rows():
    rows = []
    for line in (BAGS / 'README.md').read_text().splitlines():
        m = re.match(r'\| `(\w+\.mcap)` \| (\w+) \| [^|]+ \| ([-\d. ]+) \| (\d+) \| (\d+) \| '
                     r'([\d.]+) \|', line)
        if m:
            rows.append((m.group(1), m.group(2), [float(v) for v in m.group(3).split()],
                         int(m.group(4)), int(m.group(5)), float(m.group(6))))
    return rows


def test_readme_lists_every_bag():
    listed = {r[0] for r in readme_rows()}
    assert listed == {p.name for p in BAGS.glob('*.mcap')}
    assert sum(p.stat().st_size for p in BAGS.glob('*.mcap')) < 60e6


@pytest.mark.parametrize('row', readme_rows(), ids=lambda r: r[0])
def test_bag_info_matches_readme(row):
    name, run, start, images, messages, duration = row
    info = read_info(BAGS / name)
    assert info.topics['/camera/image_raw/compressed'].count == images
    assert info.message_count == messages
    assert info.duration_s == pytest.approx(duration, abs=0.05)
    meta = info.metadata['semantic_vtr']
    assert meta['run'] == run
    assert [float(meta['start_x']), float(meta['start_y']), float(meta['start_yaw_deg'])] == \
        pytest.approx(start, abs=1e-3)


def test_teach_bag_replays_through_bag_player():
    bag = BAGS / 'lab_teach.mcap'
    topics = ['/ground_truth/pose', '/camera/camera_info']
    got = replay_bag(bag, {t: BagReader(bag).topics[t].typename for t in topics},
                     topics=topics, rate=25.0, raw=True, timeout_s=30.0)
    for t in topics:
        sent = [m.data for m in BagReader(bag).messages([t])]
        assert [bytes(m.msg) for m in got if m.topic == t] == sent


@pytest.mark.parametrize('name', sorted(p.name for p in BAGS.glob('*.mcap')))
def test_every_committed_bag_reads_in_every_reader_and_has_its_tf_tree(name):
    """ROS 2 schemas: the official MCAP ROS 2 decoder, rosbags' AnyReader and the project's
    reader decode every message; /tf and /tf_static make odom -> base_link ->
    camera_optical_frame."""
    import sys
    sys.path.insert(0, str(Path(__file__).parent))
    from bag_readers import decoded_by_every_reader
    from semantic_vtr.io.tf_tree import read_tf_tree
    counts = decoded_by_every_reader(BAGS / name)
    assert counts['mcap_ros2'] == counts['rosbags'] == counts['semantic_vtr'] == \
        read_info(BAGS / name).message_count, counts
    tree = read_tf_tree(BAGS / name)
    assert tree.chain('camera_optical_frame') == ['odom', 'base_link', 'camera_optical_frame']
    assert tree.edges['base_link'].count == read_info(BAGS / name).topics['/odom'].count
