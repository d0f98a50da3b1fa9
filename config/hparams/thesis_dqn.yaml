# Table B.2 of the thesis: the adapted Q-learning baseline (algorithm 4).
# Keys are the fields of hrl_agent.learn.config.DQNConfig; settings the thesis does not give are
# marked "not in B.2" with the choice made.
agent: dqn
episodes: 1e4                      # C
success_threshold: 0.75            # rho
updates_per_step: 1                # algorithm 4: one update per step
q:
  hidden_sizes: [1000, 500]        # MLP: 2 layers 1000/500
  learning_rate: 2.5e-4            # alpha
  gamma: 0.85                      # gamma
  batch_size: 32
  target_update: 1000              # Q-net target update
  buffer_size: 1e6                 # ER
  eps_start: 1
  eps_end: 0.1
  eps_decay: 5e5
  learning_starts: 1000            # not in B.2
  loss: mse                        # eq. 2.19
  optimizer: adam                  # not in B.2
env:
  layout: compact_kitchen
  random_start: false
  max_episode_steps: 1000
checkpoint:
  save_every: 1
  full_replay_every: 200           # DQN replay: full snapshot every 200 saves, chunks between
