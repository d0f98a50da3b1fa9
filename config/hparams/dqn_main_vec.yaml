# dqn_main with vectorised collection (issue 13): eight episodes run in lockstep as one
# batch, acting with one forward pass of the Q-network for all live environments per step.
# Each step's transition is stored when it is taken (store_at_step; its return bound is
# raised when its episode ends), so the environments learn from, and count as tried, each
# other's steps at once. The replay ratio stays dqn_main's two updates of 64 per environment
# step (update_every lowers it). Measured against dqn_main by
# python -m hrl_agent.lab.vector_bench (results/bench/vectorised_collection.json).
agent: dqn
avoid_repeats: true
episodes: 1e5
num_envs: 8
updates_per_step: 2
update_every: 1
store_at_step: true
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
