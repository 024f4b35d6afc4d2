"""World dynamics (pure maze grid; PyBullet grid robot and lander) behind small interfaces."""
