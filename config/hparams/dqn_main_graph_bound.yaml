# dqn_main whose return bounds come from the whole known graph (graph_bound): the buffer keeps
# each distinct transition it was given, and a sampled step's TD target is at least the best
# return through any of them (the shortest known way to the goal), not only through its own
# episode; the bound rises as later episodes find ways (README, "The learners").
agent: dqn
avoid_repeats: true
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
  graph_bound: true
  input_encoding: one_hot_cell
  sparse_first_layer: true
  mask_untried: true
  mask_self_loops: true
  unique_replay: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
