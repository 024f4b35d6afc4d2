"""experiments of selfstab_ros."""
