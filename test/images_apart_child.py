"""A stand-in for ``semantic-vtr teach|repeat``'s process (run as a script by
test_node_processes): the bringup's preparation, then the detector in a process of its own fed
640x360 bgr8 images from here, each once the last was answered or 5 s went by; prints how many
images it answered."""
import sys
import time


def main(model: str, n_images: int) -> None:
    import numpy as np
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    from semantic_vtr.bringup.graph import GraphSpec
    from semantic_vtr.bringup.processes import NodeProcesses, domain_of
    from semantic_vtr.cli.teach_cmd import prepare_process
    from semantic_vtr.nodes.common import NodeThreads, reliable_qos, sensor_qos
    spec = GraphSpec('teach', 'unused.json', model_path=model, own_process=('detector',))
    prepare_process(spec)
    rclpy.init()
    procs = NodeProcesses(spec, spec.own_process, domain_of(None)).start()
    node = Node('camera_stand_in')
    answers = []
    node.create_subscription(String, 'detections', answers.append, reliable_qos(10))
    pub = node.create_publisher(Image, 'camera/image_raw', sensor_qos())
    threads = NodeThreads([node]).start()
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        rng = np.random.default_rng(0)
        for i in range(n_images):
            img = rng.integers(0, 255, (360, 640, 3), dtype=np.uint8)
            msg = Image(height=360, width=640, encoding='bgr8', step=640 * 3,
                        data=img.tobytes())
            msg.header.stamp.sec, msg.header.frame_id = 1 + i, 'camera'
            pub.publish(msg)
            # the next image once this one is answered (or lost): what is counted is what
            # the transport delivers, not how fast the detector is on a loaded machine
            wait = time.monotonic() + 5.0
            while len(answers) <= i and time.monotonic() < wait:
                time.sleep(0.01)
        time.sleep(0.5)
    finally:
        threads.shutdown(timeout_s=2.0)
        procs.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    print(len(answers), flush=True)


if __name__ == '__main__':
    main(sys.argv[1], int(sys.argv[2]))
