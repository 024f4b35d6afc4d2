"""Pure numpy worlds (dynamics only, no ROS, no PyBullet) for learning and experiments."""
