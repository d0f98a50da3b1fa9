# Ablation of dqn_fast.yaml (issue 13's ablation table): the same set with unique_replay: false.
agent: dqn
episodes: 1e5
updates_per_step: 2
torch_threads: 1
q:
  hidden_sizes: [256, 256]
  learning_rate: 1e-3
  gamma: 0.99
  batch_size: 64
  target_update: 200
  buffer_size: 1e5
  eps_start: 0.0
  eps_end: 0.0
  eps_decay: 1
  learning_starts: 64
  count_optimism: true
  untried_value: 1.0
  return_bound: true
  input_encoding: one_hot_cell
  mask_untried: true
  mask_self_loops: true
  unique_replay: false
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
