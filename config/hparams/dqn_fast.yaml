# A neural flat baseline that learns (issue 13): algorithm 4's single Q-network, made
# table-like. The position is one-hot over the 400 cells (each cell its own first-layer
# weights); directed exploration by exact counts (an untried action is worth 1 when acting
# and in the target's max, as dqn_table's Q0); the TD target is at least the best return
# the transition's own episode shows (return_bound, the neural backward sweep); every
# distinct (observation, action) is stored once (the world is deterministic); the greedy
# policy takes no untried action where some were tried and no action seen to be a costly
# no-op (a bump, an inadequate action). Two updates of 64 per step, no epsilon.
# Ablations: results/competence/ablation_dqn_fast.json (README, "The learners").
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
  unique_replay: true
env:
  max_episode_steps: 1000
checkpoint:
  save_every: 20
