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
    # greedy (the paper's Algorithm 1). Measured by `selfstab experiment lander-eval`
    # (docs/lander.md, "Recovery planning"), PyBullet lander, heuristic, the demo's shoves,
    # lambda 0.4, nu 8, 100 episodes, plan on the shipped model's transitions: greedy +3.9 points
    # vs RL-only (95% CI -9.7..+18.0), plan +7.4 (-14.3..+29.0), plan-mi +5.5 (-11.3..+22.8),
    # crashes 9% each vs 10%: no strategy is significantly better here, so the node keeps
    # greedy. Over all 12 evaluated cells (lambda 0.2) plan-mi (plan with minimal intervention)
    # is the best: mean +9.1 points vs RL-only, never significantly worse (plan +5.1);
    # plan-pm (the nominal predicted by a learned model of the policy, nominal_rollout:
    # policy) +8.4, the same within noise (paired -0.7, CI -3.4..+1.6), and +5.5 here.
    # The shipped lander models carry 20 000 recorded transitions (selfstab train
    # lander-transitions), so `strategy: plan` really plans. The lander settings (LANDER_PLANNER
    # in selfstab_ros/experiments/lander_eval.py; plan-mi adds the two nominal_* lines):
    # uncomment them, comment out strategy/nudge_period/exit_hysteresis below.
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
