# The efficient flat set the main job runs (issue 13): dqn_fast's switches (the cell one-hot
# input, exact counts, the episode's return as a floor of the TD target, the greedy masks,
# one stored copy of each observation-action pair, two updates of 64 per step, no epsilon)
# with what made the neural hierarchy learn (hrl_fast): acting takes no action twice from
# one observation in an episode while another is left (avoid_repeats), gamma 0.95, and the
# hierarchy's sub-policy network (128/128, sparse first layer).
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
  input_encoding: one_hot_cell
  sparse_first_layer: true
  mask_untried: true
  mask_self_loops: true
  unique_replay: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
