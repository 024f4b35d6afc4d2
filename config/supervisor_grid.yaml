# Supervisor for the grid robot (the paper's maze): state [row, col] as Float64MultiArray,
# actions N S E W = 0..3 as Int32, stop -1 (stay in place). See docs/supervisor.md.
#   ros2 run selfstab_ros supervisor --ros-args --params-file config/supervisor_grid.yaml
/**:
  ros__parameters:
    # Relative paths are resolved against the working directory, then the package share.
    model_path: config/models/maze_open_model.npz
    save_path: ''
    trigger: timer            # paired for the lock-step bridge (demo, tests)
    executor: single_threaded # events: rclpy.experimental.EventsExecutor, lower latency
    rate_hz: 10.0
    state_timeout: 0.5
    nominal_timeout: 0.5
    strategy: field           # routes around walls; greedy is the paper's Algorithm 1
    nudge_period: 1
    exit_hysteresis: 1
    max_nudges: 200
    block_after: 2            # bumps into a wall before the field strategy routes around it
    between_nudges: hold
    actions: ['N', 'S', 'E', 'W']   # quoted: YAML reads a bare N as a boolean
    state_type: float64_multi_array
    nominal_type: int32
    cmd_type: int32
    commands:
      N: 0
      S: 1
      E: 2
      W: 3
      stop: -1
      hold: -1
    qos:
      state: {reliability: reliable, depth: 10}
      nominal: {reliability: reliable, depth: 10}
      cmd: {reliability: reliable, depth: 10}
