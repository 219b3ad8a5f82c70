"""Thin rclpy nodes: each converts messages and parameters and calls its core."""
