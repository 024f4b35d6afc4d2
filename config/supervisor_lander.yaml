# Supervisor for the lander: the 8-D state [x, y, vx, vy, angle, angular_velocity, leg1, leg2]
# as Float64MultiArray, actions noop left main right = 0..3 as Int32, stop 0 (noop).
# The artificial safety constraint of the paper, |x| <= lambda, is the safe box below
# (lambda = 0.4 here); it overrides the model's Z so a lambda sweep needs no new model.
#   ros2 run selfstab_ros supervisor --ros-args --params-file config/supervisor_lander.yaml
/**:
  ros__parameters:
    model_path: config/models/lander_gym_safety.npz
    trigger: timer            # paired for the lock-step bridge (demo, tests)
    executor: single_threaded # events: rclpy.experimental.EventsExecutor, lower latency
    rate_hz: 50.0             # the lander's frame rate
    state_timeout: 0.2
    nominal_timeout: 0.2
    strategy: lookahead       # one-step prediction with Omega's mean change; greedy: the paper
    nudge_period: 10          # nu: every step (1-2) crashes the lander more often than no
                              # supervisor at all; 10-25 keep the score (docs/lander.md)
    exit_hysteresis: 3        # k
    max_nudges: 0
    between_nudges: nominal
    actions: [noop, left, main, right]
    safe_low: [-0.4, -.inf, -.inf, -.inf, -.inf, -.inf, -.inf, -.inf]
    safe_high: [0.4, .inf, .inf, .inf, .inf, .inf, .inf, .inf]
    state_type: float64_multi_array
    nominal_type: int32
    cmd_type: int32
    commands:
      noop: 0
      left: 1
      main: 2
      right: 3
      stop: 0
      hold: 0
