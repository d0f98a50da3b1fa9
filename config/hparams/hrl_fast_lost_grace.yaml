# hrl_fast_lost_goals whose episodes may each take 200 steps in the lost states before those
# count as having nothing left to try (lost_goals_grace): a fact wrongly taken for permanent,
# such as the saucepan in hand before any recipe has put it down, is explored a little
# further every episode, while a true dead end (the milk taken, for make_omelette) costs at
# most 200 steps of an episode (docs/lab_notes.md, "A grace in the lost states").
agent: hrl
cycles: 1e5
collect_steps: 1000
finish_episode: true
remind_every: 1
master_updates: 100
subpolicy_updates: 100
master_updates_per_step: 1
subpolicy_updates_per_step: 1
remind_updates_per_step: 2
remind_paths: true
path_source: best_stored
imprint_new_way: true
imprint_cycle_way: true
imprint_on_success: true
shorten_ways: true
shorten_pairs: true
shorten_all_tasks: true
shorten_near_cells: true
near_cells_once_met: true
shorten_budget: 2000
cap_unsolved: true
path_margin: 1.0
path_margin_weight: 10.0
num_subpolicies: 3
master_init: subpolicies
subpolicy_batch_by_k: false
shared_counts: true
avoid_repeats: true
frontier_walk: true
goal_walk: true
goal_from_known_moves: true
end_at_dead_end: true
lost_goals_after: 200
lost_goals_grace: 200
cycle_unmet_tasks: true
guard_stage_ways: true
settle_ways: true
settle_max_updates: 500
relabel: true
parallel_updates: false
fuse_updates: true
torch_threads: 1
master:
  hidden_sizes: [64, 64]
  input_encoding: one_hot_cell
  learning_rate: 1e-3
  gamma: 0.95
  batch_size: 32
  target_update: 200
  buffer_size: 2e4
  eps_start: 0.0
  eps_end: 0.0
  eps_decay: 1
  learning_starts: 64
  return_bound: true
subpolicy:
  hidden_sizes: [128, 128]
  input_encoding: one_hot_cell
  sparse_first_layer: true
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
  mask_untried: true
  mask_self_loops: true
  mask_foreign_cells: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 5
