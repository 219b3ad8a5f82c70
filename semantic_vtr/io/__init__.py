"""Input/output at the edge of the core: MCAP / rosbag2 bags."""
