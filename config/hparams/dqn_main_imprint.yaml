# dqn_main that imprints the best stored way (imprint_way): every 1,000 steps the best way
# to each task's goal its buffer holds is recorded, and every step's updates are followed by
# a large-margin step on the episode's task's way, so the greedy policy takes it instead of
# looping (README, "The learners").
agent: dqn
avoid_repeats: true
imprint_way: true
imprint_every: 1000
path_margin: 1.0
episodes: 1e5
updates_per_step: 2
torch_threads: 1
q:
  hidden_sizes: [128, 128]
  learning_rate: 1e-3
  gamma: 0.95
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
  sparse_first_layer: true
  mask_untried: true
  mask_self_loops: true
  unique_replay: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
