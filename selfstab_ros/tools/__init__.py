"""tools of selfstab_ros."""
