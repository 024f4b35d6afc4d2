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
    # greedy (the paper's Algorithm 1): the best strategy this node can run on the lander today.
    # Measured by `selfstab experiment lander-eval` (docs/lander.md, "Recovery planning"): PyBullet
    # lander, heuristic, the demo's shoves, 100 episodes: at lambda 0.4, nu 8: greedy +3.9 points
    # vs RL-only (95% CI -9.8..+18.0), crashes 9% vs 10%; lookahead -83.4 (-118.4..-49.2), 31%.
    # `plan` (state-conditioned planning on recorded transitions) is the best strategy over all
    # 12 evaluated cells (mean +5.1 points vs RL-only, greedy -11.8, lookahead -24.0). The node
    # builds it from the plan.* parameters on the model's transitions (model format v2; none:
    # it is lookahead; the shipped lander models carry none, so record some first). The
    # lander settings (selfstab_ros/experiments/lander_eval.py LANDER_PLANNER): uncomment
    # them, comment out strategy/nudge_period/exit_hysteresis below (docs/supervisor.md).
    # strategy: plan
    # nudge_period: 4         # nu = plan.hold
    # exit_hysteresis: 1
    # plan:
    #   horizon: 3            # 4**3 = 64 sequences per decision
    #   hold: 4
    #   neighbors: 32         # k of the local linear fit
    #   ridge: 0.01
    #   path_weight: 0.5
    #   safety: ['angle:-0.4:0.4:5', 'vy:-0.6:inf:5', 'x:-0.9:0.9:50', 'y:-inf:1.2:10']
    strategy: greedy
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
