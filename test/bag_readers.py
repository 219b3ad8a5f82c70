"""Open a bag with every reader a user has: the official MCAP ROS 2 decoder
(mcap-ros2-support), rosbags' AnyReader and the project's BagReader; the message count each
decoded."""
from __future__ import annotations

from pathlib import Path


def decoded_by_every_reader(path: str | Path) -> dict[str, int]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from semantic_vtr.io.bag import BagReader, deserialize
    with open(path, 'rb') as f:
        official = sum(1 for _ in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    with AnyReader([Path(path)]) as reader:
        ours_types = sum(1 for c, _, raw in reader.messages()
                         if reader.deserialize(raw, c.msgtype) is not None)
    project = sum(1 for m in BagReader(path).messages() if deserialize(m) is not None)
    return {'mcap_ros2': official, 'rosbags': ours_types, 'semantic_vtr': project}
