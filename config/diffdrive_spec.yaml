# Model spec of the onboarding example's differential-drive base (docs/onboarding.md): a
# TurtleBot-like base on nav_msgs/Odometry and geometry_msgs/Twist. State: the pose (x, y and
# the yaw of the orientation quaternion) and the measured velocities (v: twist.twist.linear.x,
# w: twist.twist.angular.z); five actions, each a Twist (linear.x, angular.z).
#   selfstab model init config/diffdrive_spec.yaml -o diffdrive_empty.npz
version: 1
name: diffdrive
state: [x, y, yaw, v, w]       # the supervisor reads these from state_fields, in this order
actions: [forward, back, left, right, brake]   # brake is the zero twist, as the stop command
legitimate:                    # L: the yard; heading and velocities unbounded
  box: {low: [-3.0, -3.0, -.inf, -.inf, -.inf], high: [3.0, 3.0, .inf, .inf, .inf]}
safe:                          # Z: where the learned policy is trusted
  box: {low: [-1.0, -1.0, -.inf, -.inf, -.inf], high: [1.0, 1.0, .inf, .inf, .inf]}
metric: {name: euclidean, weights: [1, 1, 0, 0, 0]}   # d_Z on the position only
changes:                       # Sigma: per-attribute sign of the change over one control step
  sign:
    # one control step at 10 Hz: 0.3 m/s moves 0.03 m, 1 rad/s turns 0.1 rad; the base's
    # accelerations change v by at most 0.1 m/s and w by at most 0.3 rad/s per step
    dead_band: [0.01, 0.01, 0.02, 0.02, 0.05]
    step: [0.03, 0.03, 0.1, 0.1, 0.3]
visited:                       # Psi
  deduplicate: false
dynamics:                      # what an action's effect depends on (the learned dynamics)
  depends_on: [v, w]           # not on where the base is, nor (in its own frame) its heading
  angles: [yaw]                # wraps at +-pi
  body_frame: {position: [x, y], heading: yaw}   # position changes learned in the base's frame
  scale: {v: 0.1, w: 0.3}      # one feature unit: one step's largest velocity change
  neighbors: 16
  radius: 2.0                  # a prediction needs transitions within two such units ...
  min_support: 4               # ... at least 4 of them, else it is unknown
