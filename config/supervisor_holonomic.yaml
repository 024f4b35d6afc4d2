# Supervisor of the onboarding example's holonomic robot (docs/onboarding.md): state from
# nav_msgs/Odometry (x, y), the policy's geometry_msgs/Twist in, Twist out. Remap the topics to
# the robot stack's:  state:=odom  nominal_cmd:=cmd_vel_policy  cmd:=cmd_vel
#   ros2 run selfstab_ros supervisor --ros-args --params-file config/supervisor_holonomic.yaml \
#       -r state:=odom -r nominal_cmd:=cmd_vel_policy -r cmd:=cmd_vel
# The same file configures offline learning and the what-if:
#   selfstab learn drive.mcap --params-file config/supervisor_holonomic.yaml -o model.npz
/**:
  ros__parameters:
    model_path: holonomic_model.npz   # written by selfstab learn; relative to the working dir
    trigger: paired           # one decision per odometry + policy command pair
    rate_hz: 10.0             # watchdog rate (and the control rate of trigger: timer)
    state_timeout: 0.5
    nominal_timeout: 0.5
    learning: false           # true (or selfstab call learn true): learn Omega and Psi online
    strategy: greedy
    nudge_period: 1
    exit_hysteresis: 1
    max_nudges: 300
    between_nudges: hold
    actions: ['E', 'W', 'N', 'S']   # quoted: ROS reads a bare N as a boolean
    state_type: odometry
    state_fields: [pose.pose.position.x, pose.pose.position.y]
    state_frame_id: odom      # reject odometry in another frame
    nominal_type: twist
    cmd_type: twist
    twist_tolerance: 0.1      # a policy twist farther than this from every action is rejected
    commands:                 # the twist of each action (m/s), and of stop and hold
      E: {linear: {x: 0.5}}
      W: {linear: {x: -0.5}}
      N: {linear: {y: 0.5}}
      S: {linear: {y: -0.5}}
      stop: {linear: {x: 0.0}}
      hold: {linear: {x: 0.0}}
