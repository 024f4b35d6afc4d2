# Modified Q-learning (paper 3.2.1) for the maze: read by `selfstab train maze`.
# The paper does not state its hyperparameters; these are ours (docs/maze.md).
seed: 7                       # start cells and exploration
episodes: 3000                # training episodes, each starting uniformly in the safe square
step_limit: 200               # steps after which a training episode is cut off
alpha: 0.5                    # learning rate (the training maze is deterministic)
gamma: 0.95                   # discount
epsilon_start: 1.0            # epsilon-greedy exploration, falling linearly ...
epsilon_end: 0.05             # ... to this value ...
epsilon_decay_episodes: 1500  # ... over this many episodes
q_init: 0.0                   # initial Q-value (optimistic against the -1 step reward)
goal_reward: 1000.0           # the paper's rewards inside the safe square
step_reward: -1.0
