"""The package as a ROS user installs it: ``colcon build`` in a workspace (colcon from PyPI),
then the installed console scripts (what ``ros2 run semantic_vtr <node>`` starts) with the
installed YAML, as the README's real-install commands: the installed bag_player plays the
shipped bag, the installed detector (default parameters: ``image_transport: auto``) finds
objects in its compressed images, the installed bag_recorder records them."""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

import pytest

from semantic_vtr.core.detector import default_model_path
from semantic_vtr.testing import unique_domain_id

REPO = Path(__file__).resolve().parents[1]
NODES = ('bag_player', 'bag_recorder', 'detector', 'path_follower', 'relocalizer',
         'semantic_mapper', 'slam_frontend', 'turtlebot_sim')
SKIP = ('.venv', '.git', '.cache', 'out', 'bags', 'build', 'install', 'log', '__pycache__',
        '*.egg-info', '.pytest_cache')


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    if shutil.which('colcon', path=str(Path(sys.executable).parent)) is None:
        pytest.skip('colcon is not installed (requirements/test.txt)')
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(REPO, ws / 'src' / 'semantic_vtr', ignore=shutil.ignore_patterns(*SKIP))
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix,
               PATH=f'{Path(sys.executable).parent}:{os.environ.get("PATH", "")}')
    proc = subprocess.run(['colcon', 'build', '--packages-select', 'semantic_vtr'], cwd=ws,
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    # scripts/interfaces/ (tf2_msgs, vision_msgs for the pip set-up) is not built by colcon
    assert not (ws / 'install' / 'tf2_msgs').exists()
    return ws / 'install' / 'semantic_vtr'


def _env(prefix: Path) -> dict[str, str]:
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    return dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=f'{prefix}:{sys.prefix}',
                ROS_DOMAIN_ID=str(unique_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                SEMANTIC_VTR_MODEL='')


def test_colcon_installs_every_node_its_config_launch_files_and_the_ament_marker(install):
    share = install / 'share' / 'semantic_vtr'
    for node in NODES:
        assert (install / 'lib' / 'semantic_vtr' / node).is_file(), node
        assert (share / 'config' / f'{node}.yaml').is_file(), node
    assert (share / 'package.xml').is_file()
    assert {p.name for p in (share / 'launch').glob('*.py')} >= {
        'teach.launch.py', 'repeat.launch.py', 'semantic_vtr_launch_common.py'}
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'semantic_vtr').is_file()
    # the installed code, not the checkout's, and its default model under share/semantic_vtr
    out = subprocess.run([sys.executable, '-c', (
        'import semantic_vtr, semantic_vtr.share as s, semantic_vtr.core.detector as d; '
        'print(semantic_vtr.__file__); print(s.share_dir()); print(d.default_model_path())')],
        env=_env(install), capture_output=True, text=True, timeout=60, cwd=install)
    module, share_dir, model = out.stdout.split()
    assert module.startswith(str(install)), out
    assert Path(share_dir) == share and Path(model).parent == share / 'models', out


def test_installed_nodes_detect_objects_in_the_shipped_bag(install, tmp_path):
    model = default_model_path()
    if not model.is_file():
        pytest.skip(f'detector model {model} not present (../shared/models)')
    env, lib = _env(install), install / 'lib' / 'semantic_vtr'
    config = install / 'share' / 'semantic_vtr' / 'config'
    bag = tmp_path / 'detections.mcap'
    # niceness 0: the installed node as configured, but not yielding its CPU to whatever else
    # loads the test machine (at 10 it is meant to yield to SLAM and the follower; beside a
    # benchmark it got too little to answer SIGINT within a minute)
    detector = subprocess.Popen([str(lib / 'detector'), '--ros-args', '--params-file',
                                 str(config / 'detector.yaml'), '-p', f'model_path:={model}',
                                 '-p', 'niceness:=0'],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, cwd=tmp_path)
    recorder = subprocess.Popen([str(lib / 'bag_recorder'), '--ros-args', '--params-file',
                                 str(config / 'bag_recorder.yaml'), '-p', f'bag:={bag}', '-p',
                                 'topics:=[/detections/vision]'],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, cwd=tmp_path)
    try:
        player = subprocess.run(
            [str(lib / 'bag_player'), '--ros-args', '--params-file',
             str(config / 'bag_player.yaml'), '-p', f'bag:={REPO / "bags" / "lab_fwd01.mcap"}',
             '-p', 'topics:=[/camera/image_raw/compressed]', '-p', 'publish_clock:=false',
             # at half speed the detector (newest frame, depth 1) keeps up on a loaded machine:
             # at full speed it dropped a run below 30 of the 62 images
             '-p', 'rate:=0.5',
             '-p', 'wait_for_subscribers_s:=60.0', '-p', 'shutdown_when_done:=true'],
            env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
        assert player.returncode == 0, player.stderr[-2000:]
    finally:
        for proc in (detector, recorder):
            proc.send_signal(signal.SIGINT)
        logs = [proc.communicate(timeout=60)[0] for proc in (detector, recorder)]
    from semantic_vtr.io.bag import BagReader, deserialize
    msgs = [deserialize(m) for m in BagReader(bag).messages(['/detections/vision'])]
    boxes = sum(len(m.detections) for m in msgs)
    assert len(msgs) >= 30 and boxes > 0, (len(msgs), boxes, logs)
    labels = {r.hypothesis.class_id for m in msgs for d in m.detections for r in d.results}
    assert labels, logs
