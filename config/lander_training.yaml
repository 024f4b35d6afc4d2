# Hyperparameters of the lander DQN (selfstab train lander); one section per environment.
# `quick` overrides are applied on top of a section by --quick (the tests' short run).
gym:
  seed: 0
  total_steps: 700000
  eval_every: 20000        # validation on `validation_episodes` fixed seeds; best weights kept
  validation_episodes: 20
  validation_seed: 1000    # validation seeds 1000..1019 (disjoint from evaluation seeds)
  eval_episodes: 100
  eval_seed: 10000         # final evaluation seeds 10000..10099
  dqn:
    hidden: [64, 64]
    learning_rate: 0.0005
    gamma: 0.99
    batch_size: 64
    buffer_size: 100000
    learning_starts: 5000
    train_every: 4
    tau: 0.005
    target_every: 1
    double: true
    huber_delta: 1.0
    grad_clip: 10.0
    eps_start: 1.0
    eps_end: 0.02
    eps_decay_steps: 100000
  omega:
    dead_band: 0.0001      # |delta| below this counts as "no change" of an attribute
  psi:
    every: 5               # keep every 5th visited state...
    max_states: 20000      # ...in a reservoir of at most this many
    start_step: 100000     # from the end of the exploration decay on (states of the learned policy)
bullet:
  seed: 0
  total_steps: 700000
  eval_every: 20000
  validation_episodes: 20
  validation_seed: 1000
  eval_episodes: 100
  eval_seed: 10000
  dqn:
    hidden: [64, 64]
    learning_rate: 0.0005
    gamma: 0.99
    batch_size: 64
    buffer_size: 100000
    learning_starts: 5000
    train_every: 4
    tau: 0.005
    target_every: 1
    double: true
    huber_delta: 1.0
    grad_clip: 10.0
    eps_start: 1.0
    eps_end: 0.02
    eps_decay_steps: 100000
  omega:
    dead_band: 0.0001
  psi:
    every: 5
    max_states: 20000
    start_step: 100000
quick:
  total_steps: 3000
  eval_every: 1500
  validation_episodes: 2
  eval_episodes: 3
  dqn:
    learning_starts: 500
    eps_decay_steps: 2000
    buffer_size: 5000
  psi:
    start_step: 0
