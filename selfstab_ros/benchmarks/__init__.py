"""benchmarks of selfstab_ros."""
