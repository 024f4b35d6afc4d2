"""learning of selfstab_ros."""
