# Ablation of dqn_table: no backward sweep (a Q-learning update per step only).
agent: dqn_table
episodes: 1e5
relabel: true
q:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: false
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 200
