"""The simulated TurtleBot2 world (MuJoCo rendering on the CPU). No ROS in here."""
