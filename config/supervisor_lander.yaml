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
    # greedy (the paper's Algorithm 1) is the default here; `selfstab demo` runs plan-mi on
    # config/models/lander_bullet_safety.npz instead (sim_bridge/demo.py LANDER_STRATEGY).
    # Measured on the twin of the demo's graph, which is step-identical to the nodes over DDS
    # (python -m sim_bridge.twin_eval --episodes 200 --factors; docs/lander.md, "The node over
    # DDS and the in-process evaluation"): PyBullet bridge, its shove at step 20, shoves and
    # gusts p = 0.02, heuristic, lambda 0.4, 200 paired episodes, score vs RL-only (95% CI),
    # under the model's own metric (Manhattan over all 8 values, before metric_weights):
    #   shipped bullet model:  greedy nu 8 -49.7 (-69.2..-30.0), crashes 31.5% vs 20.5%;
    #                          plan -14.1 (-31.9..+3.3); plan-mi +2.7 (-6.2..+12.3), 19.5%
    #   10-episode recording:  greedy -95.7, plan -90.3, plan-mi +1.9 (-1.5..+7.8)
    # Greedy's loss came from that metric (it picks the target eta): with the x-only
    # metric_weights below, which lander-eval measures too, the shipped file gives greedy
    # +0.2 (-13.5..+14.0), crashes 20.0% (same 200 episodes; d_Z, all plan uses, is the same
    # under both, Z bounding x alone). No strategy beats RL-only here; plan-mi is the one
    # never significantly worse. lander-eval's own setting (kicks, no gusts, x-only metric):
    # greedy +0.1, plan -3.3, plan-mi -1.9, crashes 13% each. The shipped lander models carry
    # 20 000 recorded transitions (selfstab train lander-transitions), so `strategy: plan`
    # really plans. The lander settings (LANDER_PLANNER in
    # selfstab_ros/experiments/lander_eval.py, sim_bridge/lander_strategies.py; plan-mi adds
    # the two nominal_* lines): uncomment them, comment out strategy/nudge_period/
    # exit_hysteresis below.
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
    # The shield (long-horizon model predictive shielding on the model's recorded
    # transitions, docs/lander.md): the global learned model's feature space and where it
    # applies (in flight: no leg on the ground, above the pad), and the fault detector.
    shield:
      horizon: 150            # control steps (3 s) each backup is rolled out
      samples: 16             # library backups per decision besides the plain learned LQRs
      depends_on: [vx, vy, angle, angular_velocity]
      angles: [angle]
      serves: ['leg1:-inf:0.5', 'leg2:-inf:0.5', 'y:0.03:inf']
      faults: true
      fault_response: replan
    strategy: greedy
    nudge_period: 10          # nu: every step (1-2) crashes the lander more often than no
                              # supervisor at all; 10-25 keep the score (docs/lander.md)
    exit_hysteresis: 3        # k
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
