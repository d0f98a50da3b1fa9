# dqn_main_cell_moves_lost whose updates, and the margin steps on the collected task's way
# that follow them, run after every fourth step in a lifelong stage (a new task:
# new_task_update_every: 4); joint training as in that set. A lifelong stage's updates cost
# more per step than a joint one's while its new task's search is short (README, "A
# quarter of the updates").
agent: dqn
avoid_repeats: true
frontier_walk: true
goal_walk: true
goal_from_known_moves: true
end_at_dead_end: true
lost_goals_after: 200
tried_at_step: true
imprint_way: true
cap_unsolved: true
shorten_ways: true
shorten_pairs: true
shorten_all_tasks: true
shorten_near_cells: true
near_cells_once_met: true
shorten_budget: 2000
imprint_every: 1000
path_margin: 1.0
episodes: 1e5
updates_per_step: 2
new_task_update_every: 4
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
  mask_foreign_cells: true
  moves_by_cell: true
  unique_replay: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
