# Model spec of the onboarding example's holonomic robot (docs/onboarding.md): a point that
# drives in the plane on nav_msgs/Odometry (state: x, y) and geometry_msgs/Twist (four actions).
#   selfstab model init config/holonomic_spec.yaml -o holonomic_empty.npz
version: 1
name: holonomic
state: [x, y]                  # the supervisor reads these from state_fields, in this order
actions: ['E', 'W', 'N', 'S']  # quoted: YAML reads bare yes/no/on/off (and y/n elsewhere) as booleans
legitimate:                    # L: the yard the robot may be in at all
  box: {low: [-3.0, -3.0], high: [3.0, 3.0]}
safe:                          # Z: where the learned policy is trusted
  box: {low: [-1.0, -1.0], high: [1.0, 1.0]}
metric: {name: euclidean}
changes:                       # Sigma: per-attribute sign of the change over one control step
  sign:
    # One learning step is one control step (the supervisor's rate_hz, here 10 Hz): at 0.5 m/s
    # an action moves the robot 0.05 m per step, so a dead band of 0.01 m keeps odometry noise
    # out of Omega and every real move in it.
    dead_band: 0.01
    step: 0.05
visited:                       # Psi
  deduplicate: false
dynamics:                      # what an action's effect depends on (the learned dynamics)
  depends_on: []               # nothing the supervisor sees: E moves the robot east everywhere
