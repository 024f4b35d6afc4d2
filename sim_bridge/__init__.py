"""PyBullet sim bridge: grid robot and lander worlds, Gymnasium envs, bridge and policy nodes."""
