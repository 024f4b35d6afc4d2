"""recording of selfstab_ros."""
