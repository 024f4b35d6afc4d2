"""Recording to MCAP (rosbag2-compatible) and replay: writer, reader, replay and what-if."""
