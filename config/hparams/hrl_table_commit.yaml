# The tabular hierarchy (hrl_table) with an MLSH-style committing master: it chooses a
# sub-policy at steps 0, 5, 10, ... of an episode and keeps it in between, learning one
# semi-Markov update per span. The reading of issue 14 measured for specialisation
# (hrl_specialisation); everything else as hrl_table.yaml.
agent: hrl_table
cycles: 3000
collect_steps: 2000
remind_every: 10
num_subpolicies: 3
reset_master_each_cycle: true
master_init: subpolicies
subpolicy_batch_by_k: true
master_commit_steps: 5
relabel: true
replay_size: 20000
master:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
subpolicy:
  initial_value: 1.0
  learning_rate: 1.0
  gamma: 0.99
  backward_sweep: true
env:
  max_episode_steps: 1000
checkpoint:
  # every 100 cycles (200,000 steps): 4.1.3's tables make a checkpoint of about 86 MB, and
  # saving one every 10 cycles cost about half the stage's training time again
  # (results/cycle_end/table_save_every.json)
  save_every: 100
