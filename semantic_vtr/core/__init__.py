"""Pure-Python core: numpy/OpenCV/onnxruntime only. Nothing here imports rclpy or *_msgs."""
