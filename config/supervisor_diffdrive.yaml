# Supervisor of the onboarding example's differential-drive base (docs/onboarding.md): state
# from nav_msgs/Odometry (x, y, the yaw of the orientation quaternion, v, w), the policy's
# geometry_msgs/Twist in, Twist out. Remap the topics to the robot stack's:
#   ros2 run selfstab_ros supervisor --ros-args --params-file config/supervisor_diffdrive.yaml \
#       -r state:=odom -r nominal_cmd:=cmd_vel_policy -r cmd:=cmd_vel
# The same file configures offline learning, the check and the what-if:
#   selfstab learn drive.mcap --params-file config/supervisor_diffdrive.yaml -o model.npz
#   selfstab check model.npz --params-file config/supervisor_diffdrive.yaml
/**:
  ros__parameters:
    model_path: diffdrive_model.npz   # written by selfstab learn; relative to the working dir
    trigger: paired           # one decision per odometry + policy command pair
    rate_hz: 10.0             # watchdog rate (and the control rate of trigger: timer)
    state_timeout: 0.5
    nominal_timeout: 0.5
    learning: false           # true (or selfstab call learn true): learn online
    strategy: value           # a base's moves depend on its heading: plan or value (docs)
    nudge_period: 1
    exit_hysteresis: 1
    max_nudges: 0
    between_nudges: hold
    value.hold: 5             # the value iteration holds an action 0.5 s per macro step
    value.grid: ['v:-0.3:0.3:3', 'w:-1.0:1.0:3']   # x, y: 25 nodes across L; yaw: 24
    actions: [forward, back, left, right, brake]
    state_type: odometry
    # the bare field yaw reads the yaw of pose.pose.orientation (a quaternion); a path ending
    # in yaw (pose.pose.orientation.yaw) says the same
    state_fields: [pose.pose.position.x, pose.pose.position.y, yaw, twist.twist.linear.x,
                   twist.twist.angular.z]
    state_frame_id: odom      # reject odometry in another frame
    nominal_type: twist
    cmd_type: twist
    twist_tolerance: 0.05     # a policy twist farther than this from every action is rejected
    commands:                 # the twist of each action (m/s, rad/s), and of stop and hold
      forward: {linear: {x: 0.3}}
      back: {linear: {x: -0.3}}
      left: {angular: {z: 1.0}}
      right: {angular: {z: -1.0}}
      brake: {linear: {x: 0.0}}
      stop: {linear: {x: 0.0}}
      hold: {linear: {x: 0.0}}
