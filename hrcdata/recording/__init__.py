"""Recording I/O: rosbag2-compatible MCAP writer and readers."""
