# A neural hierarchy that learns (issue 13): algorithms 2 and 3 as in thesis_hrl (per-task
# masters re-initialised every cycle over K sub-policy Q-networks, task-specific buffers,
# the remind block), with dqn_fast's ingredients in every sub-policy: the cell one-hot
# input, exact counts (an untried action is worth 1 when acting and in the target's max),
# the episode's return as a lower bound of the TD target (the neural backward sweep) and
# the greedy masks; the sub-policies share their tables of tried actions (exploration covers
# each observation-action pair once, not once per k) and learn from every step, as in the
# thesis. A fresh master starts as the sub-policies' own values (master_init: subpolicies)
# and learns a correction; each episode also trains the run's other tasks (relabel);
# collection never repeats an action from one observation within an episode while another
# is left (avoid_repeats: a fitted value cannot tell a loop from progress); gamma 0.95
# widens the gaps a loop costs; every network updates after every step as well as in the
# cycle's blocks, and a new task's steps are each followed by remind iterations on the old
# tasks (algorithm 3). Sub-policies 128/128 with the sparse first layer (the cheaper
# network: it computes the one-hot layer as a column lookup).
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
num_subpolicies: 3
master_init: subpolicies
subpolicy_batch_by_k: false
shared_counts: true
avoid_repeats: true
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
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 5
