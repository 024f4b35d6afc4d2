# A fleet of grid robots supervised from one process (see docs/fleet.md):
#   ros2 run selfstab_ros fleet --ros-args --params-file config/fleet_grid.yaml
# The fleet node lists the robots; each robot gets a supervisor /<ns>/supervisor with the topics,
# services, diagnostics and events of a single supervisor process (/r0/state, /r0/cmd, ...).
# Parameters apply as ROS applies any params file: /** to every robot, then the robot's own
# /<ns>/supervisor section. Robots naming the same model file share one loaded copy unless
# they learn (learning: true, or the ~/learn service), which gives that robot its own copy.
# Sections apply in file order, later ones winning: keep /** first, robot sections after it.
# The supervisors' own `executor` parameter is unused here: fleet_executor spins every robot.
fleet:
  ros__parameters:
    robots: ['r0', 'r1', 'r2']
    fleet_executor: events    # one executor spins every robot; see docs/fleet.md
    fleet_diagnostics: batched  # every robot's status in one /diagnostics array per period
/**:
  ros__parameters:
    # Relative paths are resolved against the working directory, then the package share.
    model_path: config/models/maze_open_model.npz
    trigger: state            # one cmd per state, as a robot's control loop sends it
    rate_hz: 10.0             # watchdog: the stop command when the state goes silent
    state_timeout: 0.5
    nominal_timeout: 0.5
    strategy: field
    nudge_period: 1
    exit_hysteresis: 1
    max_nudges: 200
    block_after: 2
    between_nudges: hold
    actions: ['N', 'S', 'E', 'W']   # quoted: YAML reads a bare N as a boolean
    state_type: float64_multi_array
    nominal_type: int32
    cmd_type: int32
    commands: {N: 0, S: 1, E: 2, W: 3, stop: -1, hold: -1}
    diagnostics_period: 1.0
/r2/supervisor:
  ros__parameters:
    # One robot differs: it is timer-driven at 20 Hz and uses the paper's greedy strategy.
    trigger: timer
    rate_hz: 20.0
    strategy: greedy
