# Ablation of dqn_table: no optimism (unseen entries at 0, the value of a loop of adequate
# actions), exploring with epsilon 0.1 instead.
agent: dqn_table
episodes: 1e5
relabel: true
q:
  initial_value: 0.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
  eps: 0.1
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 200
