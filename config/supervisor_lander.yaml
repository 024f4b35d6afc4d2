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
    # Recovery: the shield (long-horizon model predictive shielding on the model's recorded
    # transitions; docs/lander.md, "Long-horizon recovery: the shield"). At every control
    # step outside Z it rolls learned backup controllers out 150 steps on a global model of
    # those transitions and plays the best one's first action; it keeps the nominal where a
    # model of the nominal learned from its commands is predicted to bring the lander back
    # (keep_nominal), where the model knows nothing (on the legs, at the ground) and where
    # every backup is predicted to fail. It notices an engine whose observed effect no longer
    # matches the learned one (the action_broken event) and then hands control back to the
    # nominal.
    # Measured by lander-eval (both landers, shoves and gusts, the DQN, its early checkpoint
    # and the heuristic, lambda 0.2, 100 paired episodes per cell, score vs the nominal alone,
    # 95% CI): shield better in 7 of 12 cells (+10.4 to +70.4), never significantly worse
    # (lowest -6.6, -19.8..+1.8), mean +23.3; crash rate above the nominal's in 1 cell (5% vs
    # 3%); 88% of the excursions back inside (nominal alone 68%). Without keep_nominal: mean
    # +18.6, crash rate above in 2 cells. plan-mi: mean +6.3, 1 cell better, none worse;
    # greedy nu 10: mean -11.5, 4 cells significantly worse.
    #   selfstab experiment lander-eval --strategies greedy plan-mi shield --check 500
    # Decision time (selfstab bench planner): p99 12.3 ms (CPU 9.9 ms) with keep_nominal,
    # 4.4 ms without it; set keep_nominal: false where a decision must fit in 5 ms.
    # The plan settings (LANDER_PLANNER of selfstab_ros/experiments/lander_eval.py; plan-mi
    # adds the two nominal_* lines), to run plan instead: uncomment them and comment out
    # strategy/nudge_period/exit_hysteresis below.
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
    #   nominal_margin: 0.2   # plan-mi: keep the nominal when as good (< 0: always override)
    #   nominal_rollout: behaviour   # plan-pm: policy (with plan.policy_k: 5)
    strategy: shield
    nudge_period: 1           # a decision at every control step of a recovery
    exit_hysteresis: 1        # control handed back at the first state inside Z
    shield:
      horizon: 150            # control steps (3 s) each backup is rolled out
      samples: 16             # library backups per decision besides the plain learned LQRs
      # the global model's features, and where it applies: in flight (no leg on the
      # ground, above the pad)
      depends_on: [vx, vy, angle, angular_velocity]
      angles: [angle]
      serves: ['leg1:-inf:0.5', 'leg2:-inf:0.5', 'y:0.03:inf']
      faults: true            # notice an engine that stopped working
      # While one is broken: keep the nominal. Under a stuck side engine (lander-eval --fault,
      # 6 cells, 100 episodes each) both responses score below the nominal alone; keeping the
      # nominal loses 1.5-43.5 points, replanning without the engine 50-141 (docs/lander.md).
      fault_response: hands_off
      # Minimal intervention: learn the nominal from its commands and keep it wherever that
      # learned nominal is predicted to bring the lander back (docs/lander.md, the shield).
      keep_nominal: true
    max_nudges: 0
    between_nudges: nominal
    actions: [noop, left, main, right]
    safe_low: [-0.4, -.inf, -.inf, -.inf, -.inf, -.inf, -.inf, -.inf]
    safe_high: [0.4, .inf, .inf, .inf, .inf, .inf, .inf, .inf]
    # The distance of d_Z and of greedy's nearest safe target eta: x only, the constraint's
    # attribute (the model files' own is Manhattan over all 8 values, which makes greedy chase
    # a target matching y, velocities and angle too). lander-eval reads these two lines, so its
    # greedy figures are this node's.
    metric: model             # keep the model's p-norm (Manhattan)
    metric_weights: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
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
