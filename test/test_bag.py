"""MCAP bag writing, reading, validation, ``bag info`` and replay through ``bag_player``."""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest

from semantic_vtr import conversions as cv
from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.errors import BagError
from semantic_vtr.io.bag import BagReader, BagWriter, deserialize, read_info
from semantic_vtr.testing import replay_bag


def write_sample_bag(path, n=20):
    """Images at 20 Hz, odometry at 40 Hz and poses: three topics, interleaved."""
    rng = np.random.default_rng(3)
    with BagWriter(path) as bag:
        for i in range(n):
            t = 1_000_000_000 + i * 50_000_000
            img = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
            bag.write('/camera/image_raw/compressed', t,
                      cv.numpy_to_compressed(img, 'png', t, 'camera_optical_frame'))
            for k in range(2):
                odom = Odometry()
                odom.header = cv.make_header(t + k * 25_000_000, 'odom')
                odom.pose.pose.position.x = i * 0.1 + k * 0.05
                bag.write('/odom', t + k * 25_000_000, odom)
            pose = PoseStamped(header=cv.make_header(t, 'slam_map'))
            pose.pose.orientation.w = 1.0
            bag.write('/slam/pose', t, pose)
    return path


def test_write_read_roundtrip(tmp_path):
    path = write_sample_bag(tmp_path / 'a.mcap')
    info = read_info(path)
    assert info.message_count == 80
    assert info.topics['/odom'].count == 40
    assert info.topics['/odom'].typename == 'nav_msgs/msg/Odometry'
    assert info.topics['/camera/image_raw/compressed'].rate_hz == pytest.approx(20.0, rel=1e-6)
    msgs = BagReader(path).read_all(['/odom'])
    assert [round(m.pose.pose.position.x, 3) for _, _, m in msgs][:4] == [0.0, 0.05, 0.1, 0.15]
    times = [m.log_time_ns for m in BagReader(path).messages()]
    assert times == sorted(times)


def test_writer_removes_partial_file_on_error(tmp_path):
    path = tmp_path / 'b.mcap'
    with pytest.raises(RuntimeError):
        with BagWriter(path) as bag:
            bag.write('/slam/pose', 1, PoseStamped())
            raise RuntimeError('crash while recording')
    assert not path.exists() and not list(tmp_path.iterdir())


def test_truncated_bag(tmp_path):
    path = write_sample_bag(tmp_path / 'c.mcap')
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match='truncated|corrupt'):
        read_info(cut)
    assert cli_main(['bag', 'info', str(cut)]) == 1


def test_corrupt_bag(tmp_path):
    path = write_sample_bag(tmp_path / 'd.mcap')
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid: mid + 64] = bytes(64)
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match='corrupt|truncated'):
        read_info(bad)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not an mcap file' * 10)
    with pytest.raises(BagError, match='corrupt|truncated'):
        read_info(junk)
    with pytest.raises(BagError, match='no such bag'):
        read_info(tmp_path / 'missing.mcap')


def test_missing_topic_and_unknown_type(tmp_path):
    path = write_sample_bag(tmp_path / 'e.mcap')
    with pytest.raises(BagError, match='no topic.*/nope'):
        list(BagReader(path).messages(['/nope']))
    odd = tmp_path / 'odd.mcap'
    with BagWriter(odd) as bag:  # a type that rosbags knows but no installed package provides
        bag.add_topic('/traj', 'trajectory_msgs/msg/JointTrajectory')
        bag.write('/traj', 5, b'\x00\x01\x00\x00\x00\x00\x00\x00',
                  typename='trajectory_msgs/msg/JointTrajectory')
    with pytest.raises(BagError, match="unknown message type 'trajectory_msgs/msg/Joint"):
        read_info(odd)


def test_bag_info_cli(tmp_path, capsys):
    path = write_sample_bag(tmp_path / 'f.mcap')
    assert cli_main(['bag', 'info', str(path), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['message_count'] == 80
    assert {t['name']: t['count'] for t in doc['topics']} == {
        '/camera/image_raw/compressed': 20, '/odom': 40, '/slam/pose': 20}
    assert cli_main(['bag', 'info', str(path)]) == 0
    assert '/odom' in capsys.readouterr().out


def test_console_script_exit_code(tmp_path):
    exe = [sys.executable, '-m', 'semantic_vtr.cli.main', 'bag', 'info', str(tmp_path / 'x.mcap')]
    res = subprocess.run(exe, capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    assert 'no such bag' in res.stderr


def test_replay_is_bit_identical(tmp_path):
    """What bag_player publishes arrives with the recorded bytes, stamps and order."""
    path = write_sample_bag(tmp_path / 'g.mcap', n=15)
    recorded = [m for m in BagReader(path).messages()]
    collect = {t: info.typename for t, info in BagReader(path).topics.items()}
    got = replay_bag(path, collect, rate=4.0, raw=True, timeout_s=30.0)
    for topic in collect:
        sent = [m.data for m in recorded if m.topic == topic]
        received = [bytes(m.msg) for m in got if m.topic == topic]
        assert received == sent, topic
    # stamps survive too (they are inside the bytes; check one decoded stream explicitly)
    odom_stamps = [cv.stamp_to_ns(deserialize(m).header.stamp) for m in recorded
                   if m.topic == '/odom']
    assert odom_stamps == sorted(odom_stamps) and len(odom_stamps) == 30


def test_replay_selected_topics_rate_and_offset(tmp_path):
    path = write_sample_bag(tmp_path / 'h.mcap', n=20)
    got = replay_bag(path, {'/odom': 'nav_msgs/msg/Odometry', '/clock': 'rosgraph_msgs/msg/Clock',
                            '/slam/pose': 'geometry_msgs/msg/PoseStamped'},
                     topics=['/odom'], rate=5.0, timeout_s=30.0)
    odom = [m for m in got if m.topic == '/odom']
    assert len(odom) == 40
    assert not [m for m in got if m.topic == '/slam/pose']
    # timing: 0.975 s of bag at rate 5 -> about 0.195 s of wall time
    span_s = (odom[-1].received_ns - odom[0].received_ns) / 1e9
    assert 0.12 < span_s < 1.0
    clocks = [cv.stamp_to_ns(m.msg.clock) for m in got if m.topic == '/clock']
    assert clocks and clocks == sorted(clocks)
    assert clocks[-1] == max(m.log_time_ns for m in BagReader(path).messages(['/odom']))


def test_a_written_bag_reads_in_the_official_mcap_ros2_decoder_and_in_rosbags(tmp_path):
    """The schemas are the ROS 2 dialect (builtin_interfaces/Time, not ROS 1's `time`): the
    mcap-ros2-support decoder and rosbags' AnyReader read every message of a bag we write."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    path = write_sample_bag(tmp_path / 'sample.mcap')
    with open(path, 'rb') as f:
        decoded = [(c.topic, m) for _, c, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == 20 * 4
    odom = [m for t, m in decoded if t == '/odom']
    assert odom[3].pose.pose.position.x == pytest.approx(0.15)
    assert odom[3].header.stamp.nanosec == 75_000_000
    with AnyReader([Path(path)]) as reader:
        n = sum(1 for _ in reader.messages())
        first = next(reader.messages(connections=[
            c for c in reader.connections if c.topic == '/slam/pose']))
        msg = reader.deserialize(first[2], first[0].msgtype)
    assert n == 80 and msg.pose.orientation.w == 1.0
